//! Volume files read a brick at a time (`VolumeSource`): raw files and raw
//! NRRD data are read in place, row by row, with positioned reads; gzip NRRD
//! data is decompressed once into a cache file and read from there.
//!
//! Positioned reads rather than a memory map: a file cut short after it was
//! opened gives a read error here (a mapping would raise SIGBUS), and the
//! pages read stay the kernel's cache, not the process's resident memory, so
//! host memory stays one brick.

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use super::raw::to_host_order;
use super::{checked_voxel_count, nrrd, Grid, RawLayout, Volume, VolumeSource, Voxels};
use crate::{Error, Result};

/// A volume file, open for reading boxes of voxels.
#[derive(Debug)]
pub struct VolumeFile {
    /// The file's name in messages.
    label: String,
    file: File,
    /// The byte where the voxels start.
    start: u64,
    grid: Grid,
    big_endian: bool,
}

impl VolumeFile {
    /// Opens a volume file as `read_volume` would read it (NRRD by its
    /// magic, otherwise raw with `raw`'s layout), checking its header and
    /// its size without reading the voxels. Gzip NRRD data is decompressed
    /// into `cache_dir()` first (once per file version), or refused where
    /// that disk lacks the room.
    pub fn open(path: &Path, raw: Option<&RawLayout>) -> Result<Self> {
        let shown = path.display().to_string();
        let io = |cause| Error::Io {
            path: shown.clone(),
            cause,
        };
        let mut magic = [0u8; 4];
        let read = File::open(path)
            .map_err(io)?
            .read_at(&mut magic, 0)
            .map_err(io)?;
        let is_nrrd = read == 4 && &magic == b"NRRD";
        match (is_nrrd, raw) {
            (true, None) => Self::open_nrrd(path),
            (false, Some(layout)) => Self::open_raw(path, layout),
            (true, Some(_)) => Err(Error::input(format!(
                "{shown} is a NRRD file, which describes itself: drop --dims and --type"
            ))),
            (false, None) => Err(Error::input(format!(
                "{shown} is not a NRRD file; for a raw file give --dims XxYxZ and --type uint8|uint16|int8|int16|float32"
            ))),
        }
    }

    fn open_raw(path: &Path, layout: &RawLayout) -> Result<Self> {
        let label = path.display().to_string();
        let grid = Grid {
            dims: layout.dims,
            spacing: layout.spacing,
            voxel_type: layout.voxel_type,
        };
        let file = Self::checked(path, &label, 0, &grid)?;
        Ok(VolumeFile {
            label,
            file,
            start: 0,
            grid,
            big_endian: layout.big_endian,
        })
    }

    fn open_nrrd(path: &Path) -> Result<Self> {
        let located = nrrd::locate(path)?;
        let grid = Grid {
            dims: located.dims,
            spacing: located.spacing,
            voxel_type: located.voxel_type,
        };
        let (data_path, label, start) = match located.gzip {
            None => (
                located.data_path.clone(),
                located.label.clone(),
                located.start,
            ),
            Some(_) => {
                let cached = decompressed(&located, &grid)?;
                let label = format!("{} (decompressed into {})", located.label, cached.display());
                (cached, label, 0)
            }
        };
        let file = Self::checked(&data_path, &label, start, &grid)?;
        Ok(VolumeFile {
            label,
            file,
            start,
            grid,
            big_endian: located.big_endian,
        })
    }

    /// Opens `path` and checks that it holds the voxels of `grid` from
    /// `start` on: a shorter file is refused before any brick is read.
    fn checked(path: &Path, label: &str, start: u64, grid: &Grid) -> Result<File> {
        let io = |cause| Error::Io {
            path: label.to_string(),
            cause,
        };
        checked_voxel_count(grid.dims).map_err(|e| Error::input(format!("{label}: {e}")))?;
        let file = File::open(path).map_err(io)?;
        let metadata = file.metadata().map_err(io)?;
        if !metadata.is_file() {
            return Err(Error::input(format!("{label}: is not a regular file")));
        }
        let needed = start + grid.bytes();
        if metadata.len() < needed {
            return Err(Error::input(format!(
                "{label}: the voxels need {needed} bytes, the file has {}: it is shorter than its header or --dims say",
                metadata.len()
            )));
        }
        Ok(file)
    }

    /// The smallest and largest raw value, from one pass over the file a
    /// slice at a time (a streamed volume's default window).
    pub fn range(&self) -> Result<(f64, f64)> {
        self.range_of(0..self.grid.dims[2])
    }

    /// `range` over the slices `slices` only (one process's share of a
    /// distributed pass; empty: the empty range, +inf to -inf).
    pub fn range_of(&self, slices: std::ops::Range<u32>) -> Result<(f64, f64)> {
        let [nx, ny, nz] = self.grid.dims;
        let slices = slices.start.min(nz)..slices.end.min(nz);
        // Slabs of about 16 MiB.
        let slice = nx as u64 * ny as u64 * self.grid.voxel_type.size() as u64;
        let slab = ((16 << 20) / slice.max(1)).clamp(1, nz as u64) as u32;
        let mut range = (f64::INFINITY, f64::NEG_INFINITY);
        for z in slices.clone().step_by(slab as usize) {
            let depth = slab.min(slices.end - z);
            let (lo, hi) = self.read_voxels([0, 0, z], [nx, ny, depth])?.range();
            range = (range.0.min(lo), range.1.max(hi));
        }
        Ok(range)
    }

    /// The voxels `origin .. origin + size`, x fastest, read straight into
    /// their own memory (byte-swapped there where the file's order is not
    /// the host's).
    fn read_voxels(&self, origin: [u32; 3], size: [u32; 3]) -> Result<Voxels> {
        use super::VoxelType as T;
        Ok(match self.grid.voxel_type {
            T::U8 => Voxels::U8(self.read_typed(origin, size)?.into()),
            T::I8 => Voxels::I8(self.read_typed(origin, size)?.into()),
            T::U16 => Voxels::U16(self.read_typed(origin, size)?.into()),
            T::I16 => Voxels::I16(self.read_typed(origin, size)?.into()),
            T::F32 => Voxels::F32(self.read_typed(origin, size)?.into()),
        })
    }

    /// `read_voxels` of voxels of type `V`.
    fn read_typed<V: bytemuck::Pod>(&self, origin: [u32; 3], size: [u32; 3]) -> Result<Vec<V>> {
        let [nx, ny, _] = self.grid.dims.map(|d| d as u64);
        let voxel = std::mem::size_of::<V>() as u64;
        let count = size.iter().map(|&s| s as u64).product::<u64>();
        let mut voxels: Vec<V> = Vec::new();
        voxels.try_reserve_exact(count as usize).map_err(|_| {
            Error::OutOfMemory(format!(
                "{}: a brick of {} bytes",
                self.label,
                count * voxel
            ))
        })?;
        voxels.resize(count as usize, V::zeroed());
        // Rows the box spans whole lie one after another in the file: whole
        // slices as one read, else whole rows as one read per slice.
        let row = size[0] as u64;
        let (run, runs_per_slice) = match (row == nx, size[1] as u64 == ny) {
            (true, true) => (count, 1),
            (true, false) => (row * size[1] as u64, 1),
            (false, _) => (row, size[1] as u64),
        };
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut voxels);
        for (i, out) in bytes
            .chunks_exact_mut((run * voxel).max(1) as usize)
            .enumerate()
        {
            let (y, z) = (i as u64 % runs_per_slice, i as u64 / runs_per_slice);
            let first =
                ((origin[2] as u64 + z) * ny + origin[1] as u64 + y) * nx + origin[0] as u64;
            self.read_at(out, first * voxel)?;
        }
        to_host_order(&mut voxels, self.big_endian);
        Ok(voxels)
    }

    /// Reads `len` bytes at `offset` of the voxels, or says where the file ended.
    fn read_at(&self, buf: &mut [u8], offset: u64) -> Result<()> {
        self.file
            .read_exact_at(buf, self.start + offset)
            .map_err(|cause| match cause.kind() {
                std::io::ErrorKind::UnexpectedEof => Error::input(format!(
                    "{}: the file ended before byte {} of its voxels: it is shorter than its header says (cut short while being read?)",
                    self.label,
                    offset + buf.len() as u64
                )),
                _ => Error::Io {
                    path: self.label.clone(),
                    cause,
                },
            })
    }
}

impl VolumeSource for VolumeFile {
    fn grid(&self) -> Grid {
        self.grid
    }

    fn read_box(&self, origin: [u32; 3], size: [u32; 3]) -> Result<Volume> {
        let voxels = self.read_voxels(origin, size)?;
        // A non-finite float voxel, named by its place in the whole volume.
        if let Voxels::F32(values) = &voxels {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                let (sx, sy) = (size[0] as usize, size[1] as usize);
                let at = [i % sx, i / sx % sy, i / (sx * sy)];
                let voxel: [usize; 3] = std::array::from_fn(|a| origin[a] as usize + at[a]);
                return Err(Error::input(format!(
                    "{}: voxel {voxel:?} is {}; voxcast refuses NaN and infinite voxels",
                    self.label, values[i]
                )));
            }
        }
        Volume::new(size, self.grid.spacing, voxels).map_err(|e| {
            Error::input(format!(
                "{}: the brick at voxel {origin:?}: {e}",
                self.label
            ))
        })
    }
}

/// Where decompressed volumes are kept: `VOXCAST_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/voxcast`, else `~/.cache/voxcast`, else the system's
/// temporary folder.
pub fn cache_dir() -> PathBuf {
    let var = |name| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("VOXCAST_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("voxcast")))
        .or_else(|| var("HOME").map(|d| d.join(".cache/voxcast")))
        .unwrap_or_else(|| std::env::temp_dir().join("voxcast"))
}

/// The decompressed voxels of a gzip NRRD file, in the cache: made once per
/// version of the file (its path, size and modification time name the
/// cache file), written to a temporary name and renamed when complete, so
/// no half-written cache file is ever read. Refused with advice where the
/// cache's disk lacks the room.
fn decompressed(located: &nrrd::Located, grid: &Grid) -> Result<PathBuf> {
    use std::hash::{Hash, Hasher};
    let label = &located.label;
    let io = |what: &Path| {
        let path = what.display().to_string();
        move |cause| Error::Io { path, cause }
    };
    let metadata = std::fs::metadata(&located.data_path).map_err(io(&located.data_path))?;
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    let canonical = located
        .data_path
        .canonicalize()
        .map_err(io(&located.data_path))?;
    (canonical, metadata.len(), metadata.modified().ok()).hash(&mut hasher);
    let dir = cache_dir();
    let stem = located
        .data_path
        .file_stem()
        .map_or("volume".into(), |s| s.to_string_lossy().into_owned());
    let cached = dir.join(format!("{stem}-{:016x}.raw", hasher.finish()));
    let expected = grid.bytes();
    if std::fs::metadata(&cached).is_ok_and(|m| m.len() == expected) {
        return Ok(cached);
    }
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let free = fs4::available_space(&dir).map_err(io(&dir))?;
    if free < expected {
        return Err(Error::input(format!(
            "{label}: gzip data streams through a decompressed copy of {expected} bytes, and {} has {free} bytes free: set VOXCAST_CACHE_DIR to a disk with room, decompress the file yourself (unu save -e raw), or render without --memory-budget",
            dir.display()
        )));
    }
    let partial = cached.with_extension(format!("partial-{}", std::process::id()));
    let result = (|| {
        let file = File::create(&partial).map_err(io(&partial))?;
        let mut out = std::io::BufWriter::new(file);
        nrrd::decompress_into(located, expected, &mut out)?;
        let file = out.into_inner().map_err(|e| io(&partial)(e.into_error()))?;
        file.sync_all().map_err(io(&partial))?;
        std::fs::rename(&partial, &cached).map_err(io(&cached))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result.map(|()| cached)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::{read_volume, VoxelType};

    /// A box read from the file, in either byte order and any shape (whole
    /// slices, whole rows, parts of rows), holds the voxels of the volume
    /// read whole.
    #[test]
    fn a_box_of_the_file_is_the_crop_of_the_volume_read_whole() {
        let dir = std::env::temp_dir().join(format!("voxcast-stream-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let volume = crate::volume::marschner_lobb_as(7, VoxelType::U16).unwrap();
        for (voxel_type, endian) in [
            (VoxelType::U16, "little"),
            (VoxelType::I16, "big"),
            (VoxelType::F32, "big"),
            (VoxelType::U8, "big"),
        ] {
            let typed = volume.converted(voxel_type);
            let mut bytes = typed.voxels().as_le_bytes().into_owned();
            if endian == "big" {
                bytes
                    .chunks_exact_mut(voxel_type.size())
                    .for_each(|c| c.reverse());
            }
            let name = match voxel_type {
                VoxelType::U8 => "uint8",
                VoxelType::U16 => "uint16",
                VoxelType::I8 => "int8",
                VoxelType::I16 => "int16",
                VoxelType::F32 => "float",
            };
            let header = format!(
                "NRRD0004\ntype: {name}\ndimension: 3\nsizes: 7 7 7\nendian: {endian}\nencoding: raw\n\n"
            );
            let path = dir.join(format!("{name}-{endian}.nrrd"));
            std::fs::write(&path, [header.as_bytes(), &bytes].concat()).unwrap();
            let whole = read_volume(&path, None).unwrap();
            assert_eq!(whole, typed, "{name} {endian}");
            let file = VolumeFile::open(&path, None).unwrap();
            for (origin, size) in [
                ([0, 0, 0], [7, 7, 7]),
                ([0, 0, 2], [7, 7, 3]),
                ([0, 1, 2], [7, 5, 3]),
                ([1, 1, 2], [4, 5, 3]),
            ] {
                assert_eq!(
                    file.read_box(origin, size).unwrap(),
                    whole.read_box(origin, size).unwrap(),
                    "{name} {endian} {origin:?} {size:?}"
                );
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
