//! The shader interfaces of `pipeline` against the compiled shaders, by naga
//! reflection: every resource a module declares is the table's binding of
//! that number, as the table says (type, format qualifier, Vulkan format,
//! dimension, access), and the module declares every binding its variant
//! needs and no other; its specialization constants have the ids of
//! `SpecId` (the bench's, of `SPEC_OVERSAMPLE`), each by name.

use std::collections::{BTreeMap, BTreeSet};

use ash::vk;

use super::pipeline::{
    voxel_format, Access, Binding, Resource, SpecId, Texels, KERNEL_BINDINGS, RAYCAST_BINDINGS,
    TILE_PUSH_BYTES,
};
use crate::correction::Correction;
use crate::correction_bench::SPEC_OVERSAMPLE;
use crate::scene::Interpolation;
use crate::shader::tests::{twin, validate};
use crate::shader::{self, RaycastVariant};
use crate::volume::VoxelType;

/// A resource of set 0, in the tables' terms.
#[derive(Debug, PartialEq)]
enum Declared {
    StorageImage {
        dim: vk::ImageViewType,
        format: vk::Format,
        glsl: String,
        access: Access,
    },
    SampledImage {
        dim: vk::ImageViewType,
    },
    Sampler,
    UniformBuffer,
    StorageBuffer {
        access: Access,
    },
}

fn view_type(dim: naga::ImageDimension) -> vk::ImageViewType {
    match dim {
        naga::ImageDimension::D1 => vk::ImageViewType::TYPE_1D,
        naga::ImageDimension::D2 => vk::ImageViewType::TYPE_2D,
        naga::ImageDimension::D3 => vk::ImageViewType::TYPE_3D,
        naga::ImageDimension::Cube => vk::ImageViewType::CUBE,
    }
}

/// The Vulkan format and the GLSL qualifier of a storage-image format.
fn storage_format(format: naga::StorageFormat) -> (vk::Format, &'static str) {
    use naga::StorageFormat as F;
    match format {
        F::R8Unorm => (vk::Format::R8_UNORM, "r8"),
        F::R16Unorm => (vk::Format::R16_UNORM, "r16"),
        F::R8Snorm => (vk::Format::R8_SNORM, "r8_snorm"),
        F::R16Snorm => (vk::Format::R16_SNORM, "r16_snorm"),
        F::R32Float => (vk::Format::R32_SFLOAT, "r32f"),
        F::Rgba8Unorm => (vk::Format::R8G8B8A8_UNORM, "rgba8"),
        F::Rgba16Unorm => (vk::Format::R16G16B16A16_UNORM, "rgba16"),
        F::Rgba8Snorm => (vk::Format::R8G8B8A8_SNORM, "rgba8_snorm"),
        F::Rgba16Snorm => (vk::Format::R16G16B16A16_SNORM, "rgba16_snorm"),
        F::Rgba32Float => (vk::Format::R32G32B32A32_SFLOAT, "rgba32f"),
        F::R8Uint => (vk::Format::R8_UINT, "r8ui"),
        F::R32Uint => (vk::Format::R32_UINT, "r32ui"),
        other => panic!("{other:?}: a format no table uses"),
    }
}

fn access(access: naga::StorageAccess) -> Access {
    use naga::StorageAccess as S;
    match access {
        a if a == S::LOAD => Access::Read,
        a if a == S::STORE => Access::Write,
        a if a == S::LOAD | S::STORE => Access::ReadWrite,
        other => panic!("{other:?}: an access no table uses"),
    }
}

/// The module's descriptors by binding number; each must be in set 0.
fn reflect(module: &naga::Module, what: &str) -> BTreeMap<u32, Declared> {
    let mut found = BTreeMap::new();
    for (_, global) in module.global_variables.iter() {
        let name = global.name.as_deref().unwrap_or("?");
        let declared = match (global.space, &module.types[global.ty].inner) {
            (
                naga::AddressSpace::Handle,
                naga::TypeInner::Image {
                    dim,
                    arrayed,
                    class: naga::ImageClass::Storage { format, access: a },
                },
            ) => {
                assert!(!arrayed, "{what}: {name} is an array image");
                let (format, glsl) = storage_format(*format);
                Declared::StorageImage {
                    dim: view_type(*dim),
                    format,
                    glsl: glsl.into(),
                    access: access(*a),
                }
            }
            (
                naga::AddressSpace::Handle,
                naga::TypeInner::Image {
                    dim,
                    arrayed: false,
                    class:
                        naga::ImageClass::Sampled {
                            kind: naga::ScalarKind::Float,
                            multi: false,
                        },
                },
            ) => Declared::SampledImage {
                dim: view_type(*dim),
            },
            (naga::AddressSpace::Handle, naga::TypeInner::Sampler { comparison: false }) => {
                Declared::Sampler
            }
            (naga::AddressSpace::Handle, other) => {
                panic!("{what}: {name} is a resource no table has a kind for: {other:?}")
            }
            (naga::AddressSpace::Uniform, _) => Declared::UniformBuffer,
            (naga::AddressSpace::Storage { access: a }, _) => {
                Declared::StorageBuffer { access: access(a) }
            }
            // Private and workgroup variables, push constants: no descriptors.
            _ => continue,
        };
        let binding = global
            .binding
            .as_ref()
            .unwrap_or_else(|| panic!("{what}: {name} has no binding"));
        assert_eq!(binding.group, 0, "{what}: {name} is not in set 0");
        let twice = found.insert(binding.binding, declared);
        assert!(twice.is_none(), "{what}: binding {} twice", binding.binding);
    }
    found
}

/// The size of the module's push-constant block, if it has one.
fn push_constant_bytes(module: &naga::Module) -> Option<u32> {
    let global = module
        .global_variables
        .iter()
        .map(|(_, g)| g)
        .find(|g| g.space == naga::AddressSpace::Immediate)?;
    Some(module.types[global.ty].inner.size(module.to_ctx()))
}

/// The value of `name` in `defines`.
fn define<'a>(defines: &'a [(&str, String)], name: &str) -> &'a str {
    defines
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, v)| v.as_str())
        .unwrap_or_else(|| panic!("no define {name} in {defines:?}"))
}

/// What the table says the shader compiled with `defines` declares at `binding`.
fn expected(binding: &Binding, defines: &[(&str, String)], volume: Option<vk::Format>) -> Declared {
    match binding.resource {
        Resource::StorageImage {
            dim,
            texels,
            access,
        } => {
            let (format, glsl) = match texels {
                Texels::Voxel => {
                    let format = volume.expect("a voxel format in an interface without volume");
                    (format, define(defines, "VOXEL_FORMAT"))
                }
                Texels::Fixed { glsl, format } => (format, glsl),
            };
            Declared::StorageImage {
                dim,
                format,
                glsl: glsl.into(),
                access,
            }
        }
        Resource::SampledImage { dim } => Declared::SampledImage { dim },
        Resource::Sampler => Declared::Sampler,
        Resource::UniformBuffer => Declared::UniformBuffer,
        Resource::StorageBuffer { access } => Declared::StorageBuffer { access },
    }
}

/// Checks `module` (compiled with `defines`, for a volume image of format `volume`) against `table`.
fn check_interface(
    module: &naga::Module,
    table: &[Binding],
    defines: &[(&str, String)],
    volume: Option<vk::Format>,
    what: &str,
) {
    for (i, binding) in table.iter().enumerate() {
        let again = table[..i].iter().find(|b| b.number == binding.number);
        assert!(
            again.is_none(),
            "binding {} twice in a table",
            binding.number
        );
    }
    let declared = reflect(module, what);
    for (number, found) in &declared {
        let binding = table
            .iter()
            .find(|b| b.number == *number)
            .unwrap_or_else(|| panic!("{what}: binding {number} ({found:?}) is not in the table"));
        assert_eq!(
            found,
            &expected(binding, defines, volume),
            "{what}: binding {number}, {}",
            binding.holds
        );
    }
    for binding in table {
        let needed = binding.only_with.is_none_or(|d| define(defines, d) == "1");
        let is_declared = declared.contains_key(&binding.number);
        let when = binding
            .only_with
            .map_or("always".to_string(), |d| format!("only with {d}"));
        assert!(
            is_declared == needed,
            "{what}: binding {} ({}) is{} declared; the table has it {when}",
            binding.number,
            binding.holds,
            if is_declared { "" } else { " not" },
        );
    }
}

/// Variants whose interfaces can differ: every voxel format, with and
/// without SKIP_EMPTY. The other features change with them (at no cost in
/// compilations), so that every correction is covered too.
fn variants() -> Vec<RaycastVariant> {
    let mut all = Vec::new();
    for (i, voxel_type) in VoxelType::ALL.into_iter().enumerate() {
        for skip_empty in [false, true] {
            let n = all.len();
            all.push(RaycastVariant {
                voxel_type,
                correction: Correction::ALL[n % Correction::ALL.len()],
                lighting: i % 2 == 0,
                jitter: i % 2 == 1,
                skip_empty,
                probe: false,
                interpolation: match skip_empty {
                    true => Interpolation::Hardware,
                    false => Interpolation::Exact,
                },
                quads: !skip_empty && i % 2 == 0,
                compact_segments: !skip_empty,
                bricked: skip_empty,
                blend: crate::scene::Blend::Composite,
                depth: !skip_empty && i == 0, // DEPTH is unbricked
                clip: i == 1,
                gradient_opacity: i == 2,
                adaptive: false,
            });
        }
    }
    // The projections bind no skipping structures.
    for blend in crate::scene::Blend::ALL
        .into_iter()
        .filter(|b| b.is_projection())
    {
        all.push(RaycastVariant {
            correction: Correction::None,
            lighting: false,
            skip_empty: false,
            interpolation: Interpolation::Exact,
            quads: false,
            compact_segments: false,
            bricked: false,
            blend,
            depth: false,
            clip: false,
            gradient_opacity: false,
            ..all[0]
        });
    }
    all
}

#[test]
fn the_ray_casters_bindings_are_its_table() {
    for variant in variants() {
        let defines = variant.defines();
        let module = validate(&twin("raycast.comp", &defines));
        let what = format!("shaders/raycast.comp with {defines:?}");
        let volume = Some(voxel_format(variant.voxel_type, variant.quads));
        check_interface(&module, &RAYCAST_BINDINGS, &defines, volume, &what);
        assert_eq!(
            push_constant_bytes(&module),
            Some(TILE_PUSH_BYTES),
            "{what}"
        );
    }
}

#[test]
fn the_benchs_bindings_are_the_kernel_interface() {
    let module = validate(&twin("correction_bench.comp", &[]));
    let what = "shaders/correction_bench.comp";
    check_interface(&module, &KERNEL_BINDINGS, &[], None, what);
}

/// The specialization constants' ids by the shader's names for them: the
/// named constants' from `twin` (reflected), and the workgroup size's
/// (`local_size_x_id`, `local_size_y_id`) from `words`, the module itself,
/// by its instructions (the twin has a literal workgroup size, and naga
/// cannot read the module). No other constant of `words` has an id.
fn spec_ids(twin: &naga::Module, words: &[u32], what: &str) -> BTreeMap<String, u32> {
    let mut found = BTreeMap::new();
    for (_, constant) in twin.overrides.iter() {
        let name = constant.name.clone();
        let name = name.unwrap_or_else(|| panic!("{what}: a constant without a name"));
        let id = constant
            .id
            .unwrap_or_else(|| panic!("{what}: {name} has no id"));
        found.insert(name, u32::from(id));
    }
    let (ids, workgroup) = spirv_spec_ids(words, what);
    for (name, component) in ["local_size_x_id", "local_size_y_id"].iter().zip(workgroup) {
        if let Some(&id) = ids.get(&component) {
            found.insert(name.to_string(), id);
        }
    }
    let all: BTreeSet<u32> = ids.values().copied().collect();
    let named: BTreeSet<u32> = found.values().copied().collect();
    assert_eq!(all, named, "{what}: ids of the module and of its names");
    found
}

/// The SpecId decorations of a SPIR-V module (result id -> constant id), and
/// the result ids of its workgroup size's x, y, z.
fn spirv_spec_ids(words: &[u32], what: &str) -> (BTreeMap<u32, u32>, [u32; 3]) {
    const OP_SPEC_CONSTANT_COMPOSITE: u32 = 51;
    const OP_DECORATE: u32 = 71;
    const OP_EXECUTION_MODE_ID: u32 = 331;
    const DECORATION_SPEC_ID: u32 = 1;
    const DECORATION_BUILT_IN: u32 = 11;
    const BUILT_IN_WORKGROUP_SIZE: u32 = 25;
    const EXECUTION_MODE_LOCAL_SIZE_ID: u32 = 38;
    let mut ids = BTreeMap::new();
    let mut composites = BTreeMap::new();
    let (mut built_in, mut local_size_id) = (None, None);
    let mut at = 5; // the header's five words
    while at < words.len() {
        let (count, opcode) = ((words[at] >> 16) as usize, words[at] & 0xffff);
        assert!(count > 0 && at + count <= words.len(), "{what}: bad SPIR-V");
        match (opcode, &words[at + 1..at + count]) {
            (OP_DECORATE, &[target, DECORATION_SPEC_ID, id]) => {
                ids.insert(target, id);
            }
            (OP_DECORATE, &[target, DECORATION_BUILT_IN, BUILT_IN_WORKGROUP_SIZE]) => {
                built_in = Some(target)
            }
            (OP_SPEC_CONSTANT_COMPOSITE, &[_, result, x, y, z]) => {
                composites.insert(result, [x, y, z]);
            }
            (OP_EXECUTION_MODE_ID, &[_, EXECUTION_MODE_LOCAL_SIZE_ID, x, y, z]) => {
                local_size_id = Some([x, y, z])
            }
            _ => {}
        }
        at += count;
    }
    let from_built_in = built_in.and_then(|id| composites.get(&id).copied());
    let workgroup = local_size_id.or(from_built_in);
    (
        ids,
        workgroup.unwrap_or_else(|| panic!("{what}: no specialised workgroup size")),
    )
}

#[test]
fn the_ray_casters_spec_ids_are_spec_id() {
    let expected: BTreeMap<String, u32> = SpecId::ALL
        .iter()
        .map(|&id| (id.glsl_name().to_string(), id as u32))
        .collect();
    assert_eq!(expected.len(), SpecId::ALL.len(), "a name twice");
    for variant in variants() {
        let defines = variant.defines();
        let what = format!("shaders/raycast.comp with {defines:?}");
        let module = validate(&twin("raycast.comp", &defines));
        let words = shader::raycast(variant).unwrap();
        assert_eq!(spec_ids(&module, &words, &what), expected, "{what}");
    }
}

#[test]
fn the_benchs_spec_ids_are_its_own() {
    let what = "shaders/correction_bench.comp";
    let module = validate(&twin("correction_bench.comp", &[]));
    let words = shader::correction_bench().unwrap();
    // A kernel's workgroup size is `SpecId::WorkgroupX`, as `pipeline::check` fills it.
    let x = SpecId::WorkgroupX;
    let expected = BTreeMap::from([
        (x.glsl_name().to_string(), x as u32),
        ("OVERSAMPLE".to_string(), SPEC_OVERSAMPLE),
    ]);
    assert_eq!(spec_ids(&module, &words, what), expected, "{what}");
}
