//! Compiled modules kept on disk between processes, so that a scene's
//! pipeline does not wait for glslang. A process's first compilation builds
//! glslang's built-in symbol tables for every shader stage, about 0.3 s on
//! this project's machine, and each module then takes about 13 ms; the
//! driver's own compilation is cached by the driver (Mesa keeps lavapipe's
//! in `~/.cache/mesa_shader_cache`).
//!
//! A module is named by a 128-bit hash of everything that shapes it: this
//! file format, the crate's version, the dependency versions it was built
//! with (`Cargo.lock`, glslang's among them), the file compiled, the
//! `#define`s and the text of every source it can include (the embedded ones,
//! or `VOXCAST_SHADER_DIR`'s). A file is used only when its header holds
//! that name and a checksum of its words; anything else (a truncated or
//! corrupted file, one from another build) is compiled again and replaced.
//! Files are written under a temporary name and renamed when complete, so
//! concurrent processes (MPI ranks, test binaries) never read a partial one.
//! The cache is an optimisation: where its folder cannot be written, modules
//! are compiled as if it were absent. It keeps at most `MAX_MODULES` files
//! (about 85 MiB): each edit of a shader names new modules, so a store past
//! that removes the oldest written half.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use xxhash_rust::xxh3::{xxh3_128, xxh3_64};

use crate::Result;

/// The first bytes of a cache file, with the format's version.
const MAGIC: &[u8; 8] = b"VXSPIRV1";

/// The most modules the folder keeps: three builds' worth of the variants
/// the tests compile (646, 27 MiB, at 5b13560).
pub const MAX_MODULES: usize = 2048;

/// The dependency versions this binary was built with: a new glslang may
/// write other words for the same source.
const LOCKED_DEPENDENCIES: &str = include_str!("../Cargo.lock");

/// The name of a module: a hash of what shapes its words.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ModuleKey(u128);

impl ModuleKey {
    /// The key of `file` compiled with `defines`, whose includable sources
    /// are `sources` (name and text).
    pub fn new(file: &str, defines: &[(&str, String)], sources: &[(&str, String)]) -> Self {
        let mut text = Vec::new();
        let mut field = |bytes: &[u8]| {
            // Length-prefixed, so that no two lists of fields run together
            // into the same bytes.
            text.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
            text.extend_from_slice(bytes);
        };
        field(MAGIC);
        field(env!("CARGO_PKG_VERSION").as_bytes());
        field(LOCKED_DEPENDENCIES.as_bytes());
        field(file.as_bytes());
        for (name, value) in defines {
            field(name.as_bytes());
            field(value.as_bytes());
        }
        for (name, source) in sources {
            field(name.as_bytes());
            field(source.as_bytes());
        }
        ModuleKey(xxh3_128(&text))
    }

    fn file_name(self) -> String {
        format!("{:032x}.spv", self.0)
    }
}

/// The folder modules are kept in: `spirv` in the volume cache's folder
/// (`crate::volume::cache_dir`).
pub fn module_dir() -> PathBuf {
    crate::volume::cache_dir().join("spirv")
}

/// The module named `key` from `dir`, or `compile`'s, which is then stored
/// there. The bool says whether it came from the cache.
pub fn load_or_compile(
    dir: &Path,
    key: ModuleKey,
    compile: impl FnOnce() -> Result<Vec<u32>>,
) -> Result<(Vec<u32>, bool)> {
    let path = dir.join(key.file_name());
    if let Some(words) = std::fs::read(&path).ok().and_then(|b| decode(&b, key)) {
        return Ok((words, true));
    }
    let words = compile()?;
    // Best effort: a cache that cannot be written leaves the module as
    // compiled.
    let _ = store(dir, &path, key, &words);
    Ok((words, false))
}

/// A file's bytes: the magic, the key, the word count, a checksum of the
/// words' bytes, then the words (little-endian).
fn encode(key: ModuleKey, words: &[u32]) -> Vec<u8> {
    let body: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let mut bytes = Vec::with_capacity(40 + body.len());
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&key.0.to_le_bytes());
    bytes.extend_from_slice(&(words.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&xxh3_64(&body).to_le_bytes());
    bytes.extend_from_slice(&body);
    bytes
}

/// The words of a file's bytes if it is a whole, intact module for `key`.
fn decode(bytes: &[u8], key: ModuleKey) -> Option<Vec<u32>> {
    let (magic, rest) = bytes.split_first_chunk::<8>()?;
    let (stored_key, rest) = rest.split_first_chunk::<16>()?;
    let (count, rest) = rest.split_first_chunk::<8>()?;
    let (checksum, body) = rest.split_first_chunk::<8>()?;
    let whole = magic == MAGIC
        && u128::from_le_bytes(*stored_key) == key.0
        && u64::from_le_bytes(*count).checked_mul(4) == Some(body.len() as u64)
        && u64::from_le_bytes(*checksum) == xxh3_64(body);
    let words: Vec<u32> = body
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
        .collect();
    // A SPIR-V module starts with its magic number.
    (whole && words.first() == Some(&0x0723_0203)).then_some(words)
}

fn store(dir: &Path, path: &Path, key: ModuleKey, words: &[u32]) -> std::io::Result<()> {
    // A name of this write's own: threads of one process may store the same
    // module at once.
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let write = WRITES.fetch_add(1, Ordering::Relaxed);
    std::fs::create_dir_all(dir)?;
    let partial = path.with_extension(format!("partial-{}-{write}", std::process::id()));
    let written =
        std::fs::write(&partial, encode(key, words)).and_then(|()| std::fs::rename(&partial, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    written?;
    prune(dir, MAX_MODULES)
}

/// Where `dir` holds more than `most` modules, removes the oldest written
/// until half as many remain.
fn prune(dir: &Path, most: usize) -> std::io::Result<()> {
    let mut modules: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(dir)?
        .filter_map(|entry| entry.ok())
        .filter(|entry| entry.path().extension().is_some_and(|e| e == "spv"))
        .filter_map(|entry| Some((entry.metadata().ok()?.modified().ok()?, entry.path())))
        .collect();
    if modules.len() > most {
        modules.sort();
        let excess = modules.len() - most / 2;
        for (_, path) in &modules[..excess] {
            // Another process may have removed it already.
            let _ = std::fs::remove_file(path);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    const MODULE: [u32; 4] = [0x0723_0203, 0x0001_0000, 7, 42];

    fn key(define: &str) -> ModuleKey {
        ModuleKey::new(
            "raycast.comp",
            &[("N", define.to_string())],
            &[("a.glsl", "void f() {}".into())],
        )
    }

    /// `load_or_compile` of `MODULE` in `dir`, and whether it compiled.
    fn load(dir: &Path, key: ModuleKey) -> (Vec<u32>, bool, bool) {
        let compiled = Cell::new(false);
        let (words, cached) = load_or_compile(dir, key, || {
            compiled.set(true);
            Ok(MODULE.to_vec())
        })
        .unwrap();
        (words, cached, compiled.get())
    }

    #[test]
    fn a_module_is_compiled_once_then_read() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(load(dir.path(), key("1")), (MODULE.to_vec(), false, true));
        assert_eq!(load(dir.path(), key("1")), (MODULE.to_vec(), true, false));
        // Another define is another module.
        assert_eq!(load(dir.path(), key("2")), (MODULE.to_vec(), false, true));
    }

    #[test]
    fn the_key_covers_defines_and_sources() {
        let base = key("1");
        assert_ne!(base, key("2"));
        let other_source = ModuleKey::new(
            "raycast.comp",
            &[("N", "1".into())],
            &[("a.glsl", "void f() { }".into())],
        );
        assert_ne!(base, other_source);
        // Fields cannot run together: ("N", "12") is not ("N1", "2").
        let a = ModuleKey::new("f", &[("N", "12".into())], &[]);
        let b = ModuleKey::new("f", &[("N1", "2".into())], &[]);
        assert_ne!(a, b);
    }

    #[test]
    fn a_damaged_file_is_compiled_again_and_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let k = key("1");
        let path = dir.path().join(k.file_name());
        let good = encode(k, &MODULE);
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 1;
        let mut other_key = good.clone();
        other_key[8] ^= 1;
        let damaged = [
            good[..good.len() - 1].to_vec(), // truncated
            flipped,
            other_key,
            Vec::new(),
            b"not a module".to_vec(),
        ];
        for bytes in damaged {
            std::fs::write(&path, &bytes).unwrap();
            assert_eq!(load(dir.path(), k), (MODULE.to_vec(), false, true));
            assert_eq!(std::fs::read(&path).unwrap(), good);
        }
    }

    #[test]
    fn a_folder_that_cannot_be_written_leaves_the_module_compiled() {
        let dir = tempfile::tempdir().unwrap();
        // A file where the folder should be.
        let blocked = dir.path().join("spirv");
        std::fs::write(&blocked, b"").unwrap();
        for _ in 0..2 {
            assert_eq!(load(&blocked, key("1")), (MODULE.to_vec(), false, true));
        }
    }

    #[test]
    fn past_the_most_modules_the_oldest_written_go() {
        let dir = tempfile::tempdir().unwrap();
        let start = std::time::SystemTime::UNIX_EPOCH + std::time::Duration::from_secs(1 << 30);
        for i in 0..9u64 {
            let path = dir.path().join(format!("{i}.spv"));
            std::fs::write(&path, b"").unwrap();
            let file = std::fs::File::options().write(true).open(&path).unwrap();
            file.set_modified(start + std::time::Duration::from_secs(i))
                .unwrap();
        }
        std::fs::write(dir.path().join("other.txt"), b"").unwrap();
        let left = || {
            let mut names: Vec<String> = std::fs::read_dir(dir.path())
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            names.sort();
            names
        };
        prune(dir.path(), 9).unwrap();
        assert_eq!(left().len(), 10, "at the limit nothing goes");
        prune(dir.path(), 8).unwrap();
        assert_eq!(left(), ["5.spv", "6.spv", "7.spv", "8.spv", "other.txt"]);
    }

    #[test]
    fn a_failed_compilation_stores_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let failed = load_or_compile(dir.path(), key("1"), || {
            Err(crate::Error::Shader("no".into()))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
