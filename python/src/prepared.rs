//! The scenes a Renderer keeps prepared (uploaded, skipping structures
//! built, pipeline compiled), so that renders of the same volume reuse them.
//!
//! A render whose voxels (an xxh3 hash of their bytes, with shape, spacing
//! and type) and settings are a kept scene's renders it as it is; one whose
//! pipeline (voxel type, N, correction, lighting, projection, ...) is a kept
//! scene's takes it with a new transfer function, camera and image size (a
//! table upload, `PreparedScene::set_transfer`). Any other prepares a scene
//! of its own. At most `MAX_SCENES` are kept, with at most `MAX_DEVICE_BYTES`
//! of volumes on the device between them (the newest is always kept), the
//! least recently used given up first; a scene the device has no memory
//! left for is prepared again after giving up all the others.

use voxcast::gpu::raycast::PreparedScene;
use voxcast::gpu::Gpu;
use voxcast::{Error, Image, Scene, Settings, Volume};

/// The most scenes kept: a sweep over the eight corrections, or over N,
/// on one volume.
pub const MAX_SCENES: usize = 8;

/// The most device memory the kept scenes' volumes take together.
pub const MAX_DEVICE_BYTES: u64 = 1 << 30;

/// What identifies a volume's voxels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct VolumeKey {
    dims: [u32; 3],
    spacing: [u32; 3],
    voxel_type: voxcast::VoxelType,
    hash: u128,
}

impl VolumeKey {
    fn of(volume: &Volume) -> VolumeKey {
        VolumeKey {
            dims: volume.dims(),
            spacing: volume.spacing().map(f32::to_bits),
            voxel_type: volume.voxel_type(),
            hash: xxhash_rust::xxh3::xxh3_128(&volume.voxels().as_le_bytes()),
        }
    }
}

/// A kept scene.
struct Prepared {
    volume: VolumeKey,
    settings: Settings,
    scene: PreparedScene,
}

/// The kept scenes, least recently used first.
#[derive(Default)]
pub struct PreparedScenes {
    kept: Vec<Prepared>,
    /// Scenes prepared so far.
    prepared: u64,
}

impl PreparedScenes {
    /// Scenes prepared so far (a reused one adds none).
    pub fn prepared(&self) -> u64 {
        self.prepared
    }

    /// One frame of `scene`, from a kept scene where one fits.
    pub fn frame(&mut self, gpu: &Gpu, scene: &Scene) -> voxcast::Result<Image> {
        let volume = VolumeKey::of(&scene.volume);
        let settings = scene.settings();
        let same = |p: &Prepared| p.volume == volume && p.settings == settings;
        let found = self.kept.iter().position(same).or_else(|| {
            // `set_transfer` fails, changing nothing, where the pipeline differs.
            self.kept
                .iter_mut()
                .position(|p| p.volume == volume && p.scene.set_transfer(gpu, scene).is_ok())
        });
        if let Some(i) = found {
            let mut p = self.kept.remove(i);
            p.settings = settings;
            let frame = p.scene.frame(gpu);
            self.kept.push(p);
            return Ok(frame?.image);
        }
        let prepared = match PreparedScene::new(gpu, scene) {
            Err(Error::OutOfMemory(_)) if !self.kept.is_empty() => {
                self.kept.clear();
                PreparedScene::new(gpu, scene)?
            }
            other => other?,
        };
        self.prepared += 1;
        let image = prepared.frame(gpu)?.image;
        self.kept.push(Prepared {
            volume,
            settings,
            scene: prepared,
        });
        while self.kept.len() > 1
            && (self.kept.len() > MAX_SCENES || self.device_bytes() > MAX_DEVICE_BYTES)
        {
            self.kept.remove(0);
        }
        Ok(image)
    }

    fn device_bytes(&self) -> u64 {
        self.kept.iter().map(|p| p.scene.volume_bytes()).sum()
    }
}
