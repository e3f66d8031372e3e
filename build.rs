//! Compiles the GLSL compute shaders in `shaders/` to SPIR-V with glslang and
//! validates the result with naga, so a broken shader fails the build with a
//! readable message instead of failing at pipeline creation.
//!
//! The ray caster is compiled once per voxel format: lavapipe (and the Vulkan
//! spec without `shaderStorageImageReadWithoutFormat`) needs a format qualifier
//! on storage images that are read, and the qualifier is a compile-time token.

use std::path::{Path, PathBuf};

use glslang::include::{IncludeHandler, IncludeResult, IncludeType};
use glslang::{Compiler, CompilerOptions, ShaderInput, ShaderSource, ShaderStage};

/// (output name, entry file, defines). Keep in sync with `src/gpu/raycast.rs` (`shader_for`).
const VARIANTS: &[(&str, &str, &[(&str, &str)])] = &[
    ("raycast_r8", "raycast.comp", &[("VOXEL_FORMAT", "r8")]),
    ("raycast_r16", "raycast.comp", &[("VOXEL_FORMAT", "r16")]),
    ("raycast_r32f", "raycast.comp", &[("VOXEL_FORMAT", "r32f")]),
];

/// Resolves `#include "file"` against `shaders/`.
struct ShaderDir(PathBuf);

impl IncludeHandler for ShaderDir {
    fn include(
        &mut self,
        _ty: IncludeType,
        header_name: &str,
        _includer_name: &str,
        _include_depth: usize,
    ) -> Option<IncludeResult> {
        let path = self.0.join(header_name);
        let data = std::fs::read_to_string(&path).ok()?;
        Some(IncludeResult {
            name: header_name.to_string(),
            data,
        })
    }
}

fn main() {
    let shader_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    println!("cargo:rerun-if-changed=shaders");
    for entry in std::fs::read_dir(&shader_dir).expect("shaders/ exists") {
        println!(
            "cargo:rerun-if-changed={}",
            entry.expect("readable").path().display()
        );
    }

    let compiler = Compiler::acquire().expect("glslang initialises");
    let mut failures = Vec::new();
    for (name, file, defines) in VARIANTS {
        // naga cannot parse a spec-constant workgroup size, so it validates a
        // twin built with NAGA_VALIDATION (a literal size, all else the same).
        let mut twin_defines = defines.to_vec();
        twin_defines.push(("NAGA_VALIDATION", "1"));
        let checked = compile(compiler, &shader_dir, file, &twin_defines)
            .and_then(|twin| validate(&twin).map_err(|e| format!("naga rejects the SPIR-V: {e}")))
            .and_then(|()| compile(compiler, &shader_dir, file, defines));
        match checked {
            Ok(words) => {
                let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
                std::fs::write(out_dir.join(format!("{name}.spv")), bytes)
                    .expect("OUT_DIR writable");
            }
            Err(message) => {
                failures.push(format!("shaders/{file} ({name}, {defines:?}):\n{message}"))
            }
        }
    }
    if !failures.is_empty() {
        // A panic message is what cargo shows for a failed build script.
        panic!("\n\nshader build failed:\n{}\n", failures.join("\n\n"));
    }
}

fn compile(
    compiler: &Compiler,
    dir: &Path,
    file: &str,
    defines: &[(&str, &str)],
) -> Result<Vec<u32>, String> {
    let text = std::fs::read_to_string(dir.join(file)).map_err(|e| format!("cannot read: {e}"))?;
    let source = ShaderSource::from(text);
    let defines: Vec<(&str, Option<&str>)> = defines.iter().map(|(k, v)| (*k, Some(*v))).collect();
    let mut includes = ShaderDir(dir.to_path_buf());
    let input = ShaderInput::new(
        &source,
        ShaderStage::Compute,
        &CompilerOptions::default(),
        Some(&defines[..]),
        Some(&mut includes),
    )
    .map_err(|e| e.to_string())?;
    let shader = compiler.create_shader(input).map_err(|e| e.to_string())?;
    shader.compile().map_err(|e| e.to_string())
}

fn validate(words: &[u32]) -> Result<(), String> {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    let module = naga::front::spv::parse_u8_slice(&bytes, &naga::front::spv::Options::default())
        .map_err(|e| e.to_string())?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    )
    .validate(&module)
    .map_err(|e| format!("{:?}", e.into_inner()))?;
    Ok(())
}
