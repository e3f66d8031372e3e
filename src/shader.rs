//! The compute shaders, compiled from GLSL to SPIR-V with glslang at run time,
//! one module per *variant*: the features a scene uses are `#define`d in and
//! everything else is left out by the preprocessor, so a pipeline carries only
//! its scene's code (no pow/exp/log without a method or lighting that needs
//! them, no gradient loads without lighting). N, the projection and the
//! workgroup stay specialization constants (numbers, not code).
//!
//! The facts the shaders share with Rust (limits, tolerances, the methods'
//! codes and functions) are not written in GLSL: `facts.glsl` and
//! `segment_methods.glsl` are generated here from the Rust constants and the
//! correction table, and served to `#include`.
//!
//! Modules are compiled once per process and variant and kept, in memory and
//! on disk (`crate::shader_cache`: glslang's first compilation in a process
//! costs about 0.3 s, most of a scene's preparation). The tests in
//! this module validate every variant with naga and reflect the uniform block.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use glslang::include::{IncludeHandler, IncludeResult, IncludeType};
use glslang::{Compiler, CompilerOptions, ShaderInput, ShaderSource, ShaderStage};

use crate::adaptive::{LEVEL_SHIFT, MAX_ADAPTIVE_DISTANCE};
use crate::correction::{
    pow2, Correction, Scheme, EXACT_MAX_ITERATIONS, MAX_OVERSAMPLE, POW_TARGET_RESCALE,
};
use crate::cpu::real::Real;
use crate::gradient_opacity::MAX_GRADIENT_POINTS;
use crate::scene::{Blend, Interpolation, CROP_MARGIN, MAX_CLIP_PLANES};
use crate::shader_cache::{self, ModuleKey};
use crate::skip::LEAP_MARGIN;
use crate::volume::VoxelType;
use crate::{Error, Result};

/// The shader sources, embedded so the binary runs from anywhere.
const SOURCES: &[(&str, &str)] = &[
    ("raycast.comp", include_str!("../shaders/raycast.comp")),
    (
        "correction.glsl",
        include_str!("../shaders/correction.glsl"),
    ),
    (
        "correction_bench.comp",
        include_str!("../shaders/correction_bench.comp"),
    ),
];

/// What one ray-caster module is compiled for: the code-shaping features of a
/// scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RaycastVariant {
    /// The storage-image format of the volume (a compile-time token in GLSL).
    pub voxel_type: VoxelType,
    /// The opacity correction: only its code is compiled in.
    pub correction: Correction,
    /// Gradient-based Blinn-Phong shading.
    pub lighting: bool,
    /// Seeded per-pixel jitter of the ray start.
    pub jitter: bool,
    /// Empty-space skipping over the bricks of the empty-space grid (binding 5).
    pub skip_empty: bool,
    /// The probe instead of the ray caster (`PreparedScene::probe`); with
    /// it, `correction` is `None` and the other features are off.
    pub probe: bool,
    /// Exact trilinear reconstruction from 8 loads, or the device's filter.
    pub interpolation: Interpolation,
    /// The volume image holds quads (`QUADS`, src/gpu/quads.rs): each texel
    /// its voxel and the three after it in x and y, so exact interpolation
    /// loads a cell in 2 texels, not 8 (exact interpolation only).
    pub quads: bool,
    /// Per-segment methods keep 2 floats a sample and classify again when
    /// they composite (`Tuning::compact_segments`; the same image).
    pub compact_segments: bool,
    /// One pass per brick of a partitioned volume (src/partition.rs): the
    /// volume image holds one brick, and the pass composites the segments it
    /// owns, continuing from the image the bricks before it left.
    pub bricked: bool,
    /// Compositing, or an intensity projection (`PROJECTION`: no correction,
    /// lighting or skipping code).
    pub blend: Blend,
    /// Each ray's depth too (`DEPTH`, binding 9; unbricked compositing).
    pub depth: bool,
    /// A crop box or clipping planes (`CLIP`: samples outside are dropped).
    pub clip: bool,
    /// Opacity times a factor of the gradient magnitude (`GRADIENT_OPACITY`).
    pub gradient_opacity: bool,
    /// Adaptive sampling (`ADAPTIVE`, with `skip_empty`): N per brick, up
    /// to the OVERSAMPLE constant (`crate::adaptive`).
    pub adaptive: bool,
}

impl RaycastVariant {
    /// Every variant (for tests that validate them all).
    pub fn all() -> Vec<RaycastVariant> {
        let mut all = Vec::new();
        for voxel_type in VoxelType::ALL {
            // Skipping, exact interpolation, unlit, no jitter.
            let plain = RaycastVariant {
                voxel_type,
                correction: Correction::Polyfit,
                lighting: false,
                jitter: false,
                skip_empty: true,
                probe: false,
                interpolation: Interpolation::Exact,
                quads: false,
                compact_segments: false,
                bricked: false,
                blend: Blend::Composite,
                depth: false,
                clip: false,
                gradient_opacity: false,
                adaptive: false,
            };
            for correction in Correction::ALL {
                for lighting in [false, true] {
                    for jitter in [false, true] {
                        for skip_empty in [false, true] {
                            all.push(RaycastVariant {
                                correction,
                                lighting,
                                jitter,
                                skip_empty,
                                ..plain
                            });
                        }
                    }
                }
                // Compact segments for the per-segment methods, and bricked
                // passes of every method, with and without lighting's gradient.
                for lighting in [false, true] {
                    if correction.is_per_segment() {
                        all.push(RaycastVariant {
                            correction,
                            lighting,
                            compact_segments: true,
                            ..plain
                        });
                    }
                    all.push(RaycastVariant {
                        correction,
                        lighting,
                        bricked: true,
                        ..plain
                    });
                }
            }
            // The device's filter, with and without lighting's gradient.
            for lighting in [false, true] {
                all.push(RaycastVariant {
                    lighting,
                    interpolation: Interpolation::Hardware,
                    ..plain
                });
            }
            // A bricked pass with jitter and without skipping.
            all.push(RaycastVariant {
                jitter: true,
                skip_empty: false,
                bricked: true,
                ..plain
            });
            all.push(RaycastVariant::probe(voxel_type));
            // Depth, with a per-segment and a per-sample correction.
            for correction in [Correction::Polyfit, Correction::Pow] {
                all.push(RaycastVariant {
                    correction,
                    depth: true,
                    ..plain
                });
            }
            // Clipped: a per-segment, a compact, a per-sample and a
            // bricked one, and a projection.
            for (correction, compact_segments, bricked, blend) in [
                (Correction::Polyfit, false, false, Blend::Composite),
                (Correction::Polyfit, true, false, Blend::Composite),
                (Correction::Pow, false, false, Blend::Composite),
                (Correction::Polyfit, false, true, Blend::Composite),
                (Correction::None, false, false, Blend::Maximum),
            ] {
                all.push(RaycastVariant {
                    correction,
                    compact_segments,
                    bricked,
                    blend,
                    skip_empty: !blend.is_projection(),
                    clip: true,
                    ..plain
                });
            }
            // Gradient opacity: every correction, lit and unlit; compact,
            // bricked and hardware-filtered.
            for correction in Correction::ALL {
                for lighting in [false, true] {
                    all.push(RaycastVariant {
                        correction,
                        lighting,
                        gradient_opacity: true,
                        ..plain
                    });
                }
            }
            for (compact_segments, bricked, interpolation) in [
                (true, false, Interpolation::Exact),
                (false, true, Interpolation::Exact),
                (false, false, Interpolation::Hardware),
            ] {
                all.push(RaycastVariant {
                    compact_segments,
                    bricked,
                    interpolation,
                    gradient_opacity: true,
                    ..plain
                });
            }
            // Adaptive sampling: every correction but pre-integration, and
            // lit a baked and a per-segment one; with jitter, depth, a cut,
            // gradient opacity, the device's filter and compact segments.
            for correction in Correction::ALL
                .into_iter()
                .filter(|c| !c.is_preintegrated())
            {
                let adaptive = RaycastVariant {
                    correction,
                    adaptive: true,
                    ..plain
                };
                all.push(adaptive);
                if matches!(correction, Correction::Table | Correction::Polyfit) {
                    all.push(RaycastVariant {
                        lighting: true,
                        ..adaptive
                    });
                }
            }
            all.push(RaycastVariant {
                correction: Correction::Pow,
                jitter: true,
                depth: true,
                clip: true,
                gradient_opacity: true,
                interpolation: Interpolation::Hardware,
                adaptive: true,
                ..plain
            });
            all.push(RaycastVariant {
                compact_segments: true,
                clip: true,
                adaptive: true,
                ..plain
            });
            // The projections, with and without jitter.
            for blend in Blend::ALL.into_iter().filter(|b| b.is_projection()) {
                for jitter in [false, true] {
                    all.push(RaycastVariant {
                        correction: Correction::None,
                        skip_empty: false,
                        jitter,
                        blend,
                        ..plain
                    });
                }
            }
            // Quad texels (src/gpu/quads.rs): every method; lit, with
            // gradient opacity, a cut and jitter; adaptive; a projection; the probe.
            for correction in Correction::ALL {
                all.push(RaycastVariant {
                    correction,
                    quads: true,
                    ..plain
                });
            }
            let quads = RaycastVariant {
                quads: true,
                ..plain
            };
            all.push(RaycastVariant {
                lighting: true,
                gradient_opacity: true,
                clip: true,
                jitter: true,
                ..quads
            });
            all.push(RaycastVariant {
                adaptive: true,
                ..quads
            });
            all.push(RaycastVariant {
                correction: Correction::None,
                skip_empty: false,
                blend: Blend::Maximum,
                ..quads
            });
            all.push(RaycastVariant {
                quads: true,
                ..RaycastVariant::probe(voxel_type)
            });
        }
        all
    }

    /// The probe's module for volumes of `voxel_type`
    /// (`gpu::raycast::PreparedScene::probe`).
    pub fn probe(voxel_type: VoxelType) -> RaycastVariant {
        RaycastVariant {
            voxel_type,
            correction: Correction::None,
            lighting: false,
            jitter: false,
            skip_empty: false,
            probe: true,
            interpolation: Interpolation::Exact,
            quads: false,
            compact_segments: false,
            bricked: false,
            blend: Blend::Composite,
            depth: false,
            clip: false,
            gradient_opacity: false,
            adaptive: false,
        }
    }

    /// The preprocessor definitions of this variant (see the head of
    /// shaders/raycast.comp).
    pub fn defines(&self) -> Vec<(&'static str, String)> {
        // A voxel a texel, or (QUADS) four, of the same type.
        let format = match (self.voxel_type, self.quads) {
            (VoxelType::U8, false) => "r8",
            (VoxelType::U16, false) => "r16",
            (VoxelType::I8, false) => "r8_snorm",
            (VoxelType::I16, false) => "r16_snorm",
            (VoxelType::F32, false) => "r32f",
            (VoxelType::U8, true) => "rgba8",
            (VoxelType::U16, true) => "rgba16",
            (VoxelType::I8, true) => "rgba8_snorm",
            (VoxelType::I16, true) => "rgba16_snorm",
            (VoxelType::F32, true) => "rgba32f",
        };
        let flag = |on: bool| (on as u32).to_string();
        let mut defines = vec![
            ("VOXEL_FORMAT", format.to_string()),
            ("LIGHTING", flag(self.lighting)),
            ("JITTER", flag(self.jitter)),
            ("SKIP_EMPTY", flag(self.skip_empty)),
            ("PROBE", flag(self.probe)),
            ("QUADS", flag(self.quads)),
            (
                "HARDWARE_INTERPOLATION",
                flag(self.interpolation == Interpolation::Hardware),
            ),
            ("COMPACT_SEGMENTS", flag(self.compact_segments)),
            ("BRICKED", flag(self.bricked)),
            ("DEPTH", flag(self.depth)),
            ("CLIP", flag(self.clip)),
            ("GRADIENT_OPACITY", flag(self.gradient_opacity)),
            ("PREINTEGRATED", flag(self.correction.is_preintegrated())),
            ("ADAPTIVE", flag(self.adaptive)),
        ];
        // A projection's function and mode (see `PROJECTION` in
        // shaders/raycast.comp).
        let projection = match self.blend {
            Blend::Composite => None,
            Blend::Maximum => Some(("maximum_intensity", 1)),
            Blend::Minimum => Some(("minimum_intensity", 2)),
            Blend::Average => Some(("average_intensity", 3)),
        };
        if let Some((function, mode)) = projection {
            defines.push(("PROJECTION", function.to_string()));
            defines.push(("PROJECTION_MODE", mode.to_string()));
        }
        match self.correction.method::<f32>().scheme {
            Scheme::Uncorrected | Scheme::Baked | Scheme::Preintegrated => {
                defines.push(("PER_SEGMENT", flag(false)))
            }
            Scheme::PerSample { glsl, .. } => {
                defines.push(("PER_SEGMENT", flag(false)));
                defines.push(("SAMPLE_CORRECTION", glsl.to_string()));
            }
            Scheme::PerSegment { glsl, .. } => {
                defines.push(("PER_SEGMENT", flag(true)));
                defines.push(("SEGMENT_FACTOR", glsl.to_string()));
            }
        }
        defines
    }
}

/// The ray caster's SPIR-V for a variant (compiled on first use).
pub fn raycast(variant: RaycastVariant) -> Result<Arc<Vec<u32>>> {
    raycast_from(variant).map(|(words, _)| words)
}

/// Where a module's words came from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ModuleSource {
    /// glslang compiled it.
    #[default]
    Compiled,
    /// The disk cache had it (`crate::shader_cache`).
    Disk,
    /// This process had compiled or read it before.
    Memory,
}

/// `raycast`, and where the module came from.
pub fn raycast_from(variant: RaycastVariant) -> Result<(Arc<Vec<u32>>, ModuleSource)> {
    static CACHE: OnceLock<Mutex<HashMap<RaycastVariant, Arc<Vec<u32>>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Some(words) = cache.lock().expect("shader cache").get(&variant) {
        return Ok((words.clone(), ModuleSource::Memory));
    }
    let (words, from_disk) = compile_cached("raycast.comp", &variant.defines())?;
    let words = Arc::new(words);
    cache
        .lock()
        .expect("shader cache")
        .insert(variant, words.clone());
    let source = match from_disk {
        true => ModuleSource::Disk,
        false => ModuleSource::Compiled,
    };
    Ok((words, source))
}

/// The correction benchmark kernel's SPIR-V (every method, chosen at run time).
pub fn correction_bench() -> Result<Arc<Vec<u32>>> {
    static MODULE: OnceLock<Arc<Vec<u32>>> = OnceLock::new();
    if let Some(words) = MODULE.get() {
        return Ok(words.clone());
    }
    let words = Arc::new(compile_cached("correction_bench.comp", &[])?.0);
    Ok(MODULE.get_or_init(|| words).clone())
}

/// `compile`, through the disk cache (`crate::shader_cache`): the bool says
/// whether the module came from it.
fn compile_cached(file: &str, defines: &[(&str, String)]) -> Result<(Vec<u32>, bool)> {
    let sources: Vec<(&str, String)> = SOURCES
        .iter()
        .map(|(name, _)| *name)
        .chain(GENERATED_SOURCES)
        .map(|name| (name, source(name).unwrap_or_default()))
        .collect();
    let key = ModuleKey::new(file, defines, &sources);
    shader_cache::load_or_compile(&shader_cache::module_dir(), key, || compile(file, defines))
}

/// Compiles one of the embedded shaders with `#define`s. A failure is a bug in
/// voxcast's shaders, reported with glslang's log.
pub fn compile(file: &str, defines: &[(&str, String)]) -> Result<Vec<u32>> {
    let failed = |e: String| Error::Shader(format!("shaders/{file} with {defines:?}: {e}"));
    let text = source(file).ok_or_else(|| failed("no such embedded shader".into()))?;
    let compiler = Compiler::acquire().ok_or_else(|| failed("glslang did not start".into()))?;
    let source = ShaderSource::from(text);
    let defines: Vec<(&str, Option<&str>)> = defines
        .iter()
        .map(|(k, v)| (*k, Some(v.as_str())))
        .collect();
    let mut includes = Embedded;
    let input = ShaderInput::new(
        &source,
        ShaderStage::Compute,
        &CompilerOptions::default(),
        Some(&defines[..]),
        Some(&mut includes),
    )
    .map_err(|e| failed(e.to_string()))?;
    let shader = compiler
        .create_shader(input)
        .map_err(|e| failed(e.to_string()))?;
    shader.compile().map_err(|e| failed(e.to_string()))
}

/// The sources written here from the Rust constants (`source` serves them).
const GENERATED_SOURCES: [&str; 2] = ["facts.glsl", "segment_methods.glsl"];

/// An embedded or generated source by its `#include` name. With the
/// environment variable `VOXCAST_SHADER_DIR` set, the embedded sources are read
/// from that directory instead: shader experiments without a rebuild.
fn source(name: &str) -> Option<String> {
    match name {
        "facts.glsl" => Some(facts()),
        "segment_methods.glsl" => Some(segment_methods()),
        _ => {
            let embedded = SOURCES.iter().find(|(n, _)| *n == name)?.1;
            match std::env::var_os("VOXCAST_SHADER_DIR") {
                Some(dir) => std::fs::read_to_string(std::path::Path::new(&dir).join(name)).ok(),
                None => Some(embedded.to_string()),
            }
        }
    }
}

/// A float as a GLSL literal that reads back as the same f32 (Rust's
/// shortest round-trip form, with a point or an exponent).
fn glsl_float(x: f32) -> String {
    format!("{x:?}")
}

/// The GLSL name of a method's code: `CORRECTION_POLYFIT_REFINED`.
pub fn code_name(correction: Correction) -> String {
    format!(
        "CORRECTION_{}",
        correction.name().to_uppercase().replace('-', "_")
    )
}

/// `facts.glsl`: the constants the shaders share with the CPU reference, and
/// every method's code.
fn facts() -> String {
    let mut text = String::from("// Written by src/shader.rs from the Rust constants.\n");
    let mut define = |name: &str, value: String| text += &format!("#define {name} {value}\n");
    define("MAX_OVERSAMPLE", MAX_OVERSAMPLE.to_string());
    define("EXACT_TOLERANCE", glsl_float(f32::EXACT_TOLERANCE));
    define("EXACT_MAX_ITERATIONS", EXACT_MAX_ITERATIONS.to_string());
    define("FLOAT_EPSILON", glsl_float(f32::EPSILON));
    define("POW_TARGET_RESCALE", glsl_float(POW_TARGET_RESCALE as f32));
    define("POW2_RESCALE", glsl_float(pow2(POW_TARGET_RESCALE)));
    define("POW2_MINUS_RESCALE", glsl_float(pow2(-POW_TARGET_RESCALE)));
    define("LEAP_MARGIN", glsl_float(LEAP_MARGIN));
    define("MAX_CLIP_PLANES", MAX_CLIP_PLANES.to_string());
    define("MAX_GRADIENT_POINTS", MAX_GRADIENT_POINTS.to_string());
    define("CROP_MARGIN", glsl_float(CROP_MARGIN));
    define("ADAPTIVE_LEVEL_SHIFT", LEVEL_SHIFT.to_string());
    define(
        "ADAPTIVE_DISTANCE_MASK",
        format!("{MAX_ADAPTIVE_DISTANCE}u"),
    );
    for correction in Correction::ALL {
        define(&code_name(correction), correction.shader_code().to_string());
    }
    text
}

/// `segment_methods.glsl`, for the correction bench: the per-segment methods'
/// codes in `ALL`'s order and `segment_factor`, which calls one by its code.
fn segment_methods() -> String {
    let methods: Vec<_> = Correction::per_segment().collect();
    let codes: Vec<_> = methods.iter().map(|&m| code_name(m)).collect();
    let mut text = format!(
        "// Written by src/shader.rs from the correction table.\n\
         #define SEGMENT_METHOD_COUNT {}\n\
         const int SEGMENT_METHODS[SEGMENT_METHOD_COUNT] = int[]({});\n\n\
         float segment_factor(int method, float a[MAX_OVERSAMPLE], int count, float inv_n) {{\n",
        methods.len(),
        codes.join(", ")
    );
    for (method, code) in methods.iter().zip(&codes) {
        if let Scheme::PerSegment { glsl, .. } = method.method::<f32>().scheme {
            text += &format!(
                "    if (method == {code}) {{\n        return {glsl}(a, count, inv_n);\n    }}\n"
            );
        }
    }
    text += "    return 1.0; // not a per-segment method: composite as sampled\n}\n";
    text
}

/// Resolves `#include "file"` against the embedded sources.
struct Embedded;

impl IncludeHandler for Embedded {
    fn include(
        &mut self,
        _ty: IncludeType,
        header_name: &str,
        _includer_name: &str,
        _include_depth: usize,
    ) -> Option<IncludeResult> {
        source(header_name).map(|data| IncludeResult {
            name: header_name.to_string(),
            data,
        })
    }
}

/// What a module contains, counted from its SPIR-V instructions: the evidence
/// that a pipeline carries only its scene's code.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Inventory {
    /// GLSL.std.450 `Pow`, `Exp`, `Exp2`, `Log`, `Log2` instructions.
    pub transcendentals: usize,
    /// Call sites of `sample_volume` (trilinear volume reads: 1 for the
    /// sample, 6 more for a central-difference gradient).
    pub volume_samples: usize,
    /// The functions in the module, by their GLSL names (main included).
    pub functions: Vec<String>,
    /// Instructions in all.
    pub instructions: usize,
}

/// Counts what a SPIR-V module contains (see `Inventory`).
pub fn inventory(words: &[u32]) -> Inventory {
    const OP_NAME: u32 = 5;
    const OP_EXT_INST: u32 = 12;
    const OP_FUNCTION: u32 = 54;
    const OP_FUNCTION_CALL: u32 = 57;
    // GLSL.std.450: Pow 26, Exp 27, Log 28, Exp2 29, Log2 30.
    const TRANSCENDENTAL: std::ops::RangeInclusive<u32> = 26..=30;
    let mut names = HashMap::new();
    let mut found = Inventory::default();
    let mut at = 5; // the header's five words
    while at < words.len() {
        let count = (words[at] >> 16) as usize;
        let opcode = words[at] & 0xffff;
        if count == 0 || at + count > words.len() {
            break; // malformed; what was counted stands
        }
        let operands = &words[at + 1..at + count];
        found.instructions += 1;
        match opcode {
            // OpName: target id, nul-terminated UTF-8. glslang names functions
            // by their signature, e.g. `sample_volume(vf3;`: keep the name.
            OP_NAME if !operands.is_empty() => {
                let bytes: Vec<u8> = operands[1..].iter().flat_map(|w| w.to_le_bytes()).collect();
                let text = String::from_utf8_lossy(&bytes);
                let name = text.split(['\0', '(']).next().unwrap_or_default();
                names.insert(operands[0], name.to_string());
            }
            // OpFunction: result type, result id, control, type.
            OP_FUNCTION if operands.len() > 1 => found
                .functions
                .push(names.get(&operands[1]).cloned().unwrap_or_default()),
            // OpFunctionCall: result type, result id, callee, arguments.
            OP_FUNCTION_CALL
                if operands.len() > 2
                    && names
                        .get(&operands[2])
                        .is_some_and(|n| n == "sample_volume") =>
            {
                found.volume_samples += 1
            }
            // OpExtInst: result type, result, set, instruction, operands. The
            // only set the shaders import is GLSL.std.450.
            OP_EXT_INST if operands.len() > 3 && TRANSCENDENTAL.contains(&operands[3]) => {
                found.transcendentals += 1
            }
            _ => {}
        }
        at += count;
    }
    found
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn naga_module(words: &[u32]) -> naga::Module {
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        naga::front::spv::parse_u8_slice(&bytes, &naga::front::spv::Options::default())
            .unwrap_or_else(|e| panic!("naga cannot read the SPIR-V: {e}"))
    }

    pub(crate) fn validate(words: &[u32]) -> naga::Module {
        let module = naga_module(words);
        naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::all(),
        )
        .validate(&module)
        .unwrap_or_else(|e| panic!("naga rejects the SPIR-V: {:?}", e.into_inner()));
        module
    }

    /// naga cannot parse the spec-constant workgroup size that
    /// `local_size_x_id` produces, so it validates a twin built with
    /// NAGA_VALIDATION (a literal size, all else the same).
    pub(crate) fn twin(file: &str, defines: &[(&'static str, String)]) -> Vec<u32> {
        let mut defines = defines.to_vec();
        defines.push(("NAGA_VALIDATION", "1".into()));
        compile(file, &defines).unwrap()
    }

    #[test]
    fn every_variant_compiles_and_validates() {
        let all = RaycastVariant::all();
        let corrections = Correction::ALL.len();
        // Lighting, jitter and skipping on and off; compact segments for
        // the per-segment methods and hardware interpolation, with lighting
        // and without; bricked passes of every correction with lighting and
        // without, and one with jitter; the probe; depth with two
        // corrections; five clipped; gradient opacity with every correction,
        // lit and unlit, and compact, bricked and filtered; adaptive
        // sampling with every correction but pre-integration, two of them
        // lit, and two with more features; the three projections with
        // jitter and without; and quad texels with every correction, lit
        // with more features, adaptive, a projection and the probe.
        let per_segment = Correction::ALL
            .iter()
            .filter(|c| c.is_per_segment())
            .count();
        assert_eq!(
            all.len(),
            VoxelType::ALL.len()
                * (corrections * 2 * 2 * 2
                    + 2 * per_segment
                    + 2
                    + corrections * 2
                    + 1
                    + 1
                    + 2
                    + 5
                    + corrections * 2
                    + 3
                    + (corrections - 1)
                    + 2
                    + 2
                    + 3 * 2
                    + corrections
                    + 4)
        );
        for variant in all {
            raycast(variant).unwrap();
            validate(&twin("raycast.comp", &variant.defines()));
        }
        validate(&twin("correction_bench.comp", &[]));
        correction_bench().unwrap();
    }

    /// The members of the uniform block at (set 0, binding 3) as (name, offset),
    /// by naga reflection, and the block's size.
    pub(crate) fn params_layout() -> (Vec<(String, u32)>, u32) {
        let variant = RaycastVariant {
            voxel_type: VoxelType::F32,
            correction: Correction::Polyfit,
            lighting: true,
            jitter: true,
            skip_empty: true,
            probe: false,
            interpolation: Interpolation::Exact,
            quads: false,
            compact_segments: false,
            bricked: false,
            blend: crate::scene::Blend::Composite,
            depth: false,
            clip: false,
            gradient_opacity: false,
            adaptive: false,
        };
        let module = validate(&twin("raycast.comp", &variant.defines()));
        let global = module
            .global_variables
            .iter()
            .map(|(_, g)| g)
            .find(|g| {
                g.space == naga::AddressSpace::Uniform
                    && g.binding
                        .as_ref()
                        .is_some_and(|b| b.group == 0 && b.binding == 3)
            })
            .expect("a uniform block at set 0, binding 3");
        // The block holds one struct, `ParamsData data` at offset 0 (the
        // shader copies it into a private variable): its members are the layout.
        let block = match &module.types[global.ty].inner {
            naga::TypeInner::Struct { members, .. } if members.len() == 1 => &members[0],
            other => panic!("binding 3 is not a block of one struct: {other:?}"),
        };
        assert_eq!(block.offset, 0, "the block's struct starts at offset 0");
        match &module.types[block.ty].inner {
            naga::TypeInner::Struct { members, span } => (
                members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                    .collect(),
                *span,
            ),
            other => panic!("binding 3's member is not a struct: {other:?}"),
        }
    }

    /// Each method's module calls the GLSL function its table entry names.
    #[test]
    fn variants_call_the_functions_the_table_names() {
        for correction in Correction::ALL {
            let variant = RaycastVariant {
                voxel_type: VoxelType::F32,
                correction,
                lighting: false,
                jitter: false,
                skip_empty: false,
                probe: false,
                interpolation: Interpolation::Exact,
                quads: false,
                compact_segments: false,
                bricked: false,
                blend: crate::scene::Blend::Composite,
                depth: false,
                clip: false,
                gradient_opacity: false,
                adaptive: false,
            };
            let found = inventory(&raycast(variant).unwrap());
            let has = |name: &str| found.functions.iter().any(|f| f == name);
            match correction.method::<f32>().scheme {
                Scheme::Uncorrected | Scheme::Baked => {
                    assert!(!has("pow_correct") && !has("quadratic_root"), "{found:?}");
                    assert!(!has("composite_interval"), "{found:?}")
                }
                Scheme::Preintegrated => {
                    assert!(has("composite_interval"), "{correction}: {found:?}")
                }
                Scheme::PerSample { glsl, .. } | Scheme::PerSegment { glsl, .. } => {
                    assert!(has(glsl), "{correction}: no {glsl} in {found:?}")
                }
            }
        }
    }

    /// facts.glsl holds the Rust constants, as literals that read back
    /// exactly, and every method's code.
    #[test]
    fn facts_are_the_rust_constants() {
        let facts = facts();
        let value = |name: &str| {
            facts
                .lines()
                .find_map(|l| l.strip_prefix(&format!("#define {name} ")))
                .unwrap_or_else(|| panic!("no {name} in {facts}"))
                .to_string()
        };
        assert_eq!(value("MAX_OVERSAMPLE"), MAX_OVERSAMPLE.to_string());
        assert_eq!(
            value("EXACT_MAX_ITERATIONS"),
            EXACT_MAX_ITERATIONS.to_string()
        );
        let float = |name: &str| value(name).parse::<f32>().unwrap();
        assert_eq!(float("EXACT_TOLERANCE"), f32::EXACT_TOLERANCE);
        assert_eq!(float("FLOAT_EPSILON"), f32::EPSILON);
        assert_eq!(float("LEAP_MARGIN"), LEAP_MARGIN);
        assert_eq!(float("POW2_RESCALE"), pow2(POW_TARGET_RESCALE));
        assert_eq!(float("POW2_MINUS_RESCALE"), pow2(-POW_TARGET_RESCALE));
        assert_eq!(float("POW_TARGET_RESCALE"), POW_TARGET_RESCALE as f32);
        assert!(value("EXACT_TOLERANCE").contains(['.', 'e']));
        for correction in Correction::ALL {
            assert_eq!(
                value(&code_name(correction)),
                correction.shader_code().to_string()
            );
        }
        assert_eq!(
            code_name(Correction::PolyfitRefined),
            "CORRECTION_POLYFIT_REFINED"
        );
    }

    #[test]
    fn inventory_counts_what_a_module_holds() {
        let words = compile("correction_bench.comp", &[]).unwrap();
        let found = inventory(&words);
        // The bench kernel holds every method, pow-target's pow and exp2 included.
        assert!(found.transcendentals >= 2, "{found:?}");
        for name in ["main", "pow_target", "exact_root", "segment_factor"] {
            assert!(
                found.functions.iter().any(|f| f == name),
                "{name}: {found:?}"
            );
        }
        assert_eq!(found.volume_samples, 0, "{found:?}"); // buffers only
        assert_eq!(inventory(&words[..5]), Inventory::default());
    }
}
