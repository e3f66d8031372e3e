//! The shader interfaces (the ray caster's and the kernels') and the compute
//! pipelines built for them: descriptor set layout, shader module and
//! specialisation constants.

use std::sync::Arc;

use ash::vk;

use super::context::Context;
use crate::error::VkContext;
use crate::scene::Interpolation;
use crate::volume::VoxelType;
use crate::{Error, Result};

/// How a shader declares its access to a binding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Access {
    /// `readonly`.
    Read,
    /// `writeonly` (no table's binding is: reflection in the tests names it).
    #[cfg_attr(not(test), allow(dead_code))]
    Write,
    /// Neither qualifier.
    ReadWrite,
}

/// A storage image's texels: its GLSL format qualifier and the Vulkan format
/// of the images bound there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Texels {
    /// `VOXEL_FORMAT`, the variant's voxel type (see `voxel_format`).
    Voxel,
    /// The same in every variant.
    Fixed {
        glsl: &'static str,
        format: vk::Format,
    },
}

/// What a binding is, as the shader declares it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Resource {
    /// `image1D`, `image2D` or `image3D` (`uimage3D` for unsigned texels).
    StorageImage {
        dim: vk::ImageViewType,
        texels: Texels,
        access: Access,
    },
    /// `texture1D`, `texture2D` or `texture3D` of floats: read through a sampler.
    SampledImage { dim: vk::ImageViewType },
    /// `sampler`.
    Sampler,
    /// A `uniform` block (std140).
    UniformBuffer,
    /// A `buffer` block (std430).
    StorageBuffer { access: Access },
}

/// One binding of a shader interface: set 0, one descriptor, compute stage.
/// `interface_tests` checks the tables against the compiled shaders.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Binding {
    pub number: u32,
    pub resource: Resource,
    /// The shader declares it only where this define is 1 (`None`: always).
    pub only_with: Option<&'static str>,
    /// What it holds.
    #[cfg_attr(
        not(test),
        expect(dead_code, reason = "documentation, shown by interface_tests")
    )]
    pub holds: &'static str,
}

impl Binding {
    pub const fn descriptor_type(&self) -> vk::DescriptorType {
        match self.resource {
            Resource::StorageImage { .. } => vk::DescriptorType::STORAGE_IMAGE,
            Resource::SampledImage { .. } => vk::DescriptorType::SAMPLED_IMAGE,
            Resource::Sampler => vk::DescriptorType::SAMPLER,
            Resource::UniformBuffer => vk::DescriptorType::UNIFORM_BUFFER,
            Resource::StorageBuffer { .. } => vk::DescriptorType::STORAGE_BUFFER,
        }
    }

    /// The format of the images bound here, for bindings whose format every
    /// variant shares; a panic otherwise (a compile-time error in `const`).
    pub const fn fixed_format(&self) -> vk::Format {
        match self.resource {
            Resource::StorageImage {
                texels: Texels::Fixed { format, .. },
                ..
            } => format,
            _ => panic!("the binding has no fixed image format"),
        }
    }

    /// A descriptor write to this binding of `set` (the caller adds the
    /// image or buffer info).
    pub fn descriptor_write<'a>(&self, set: vk::DescriptorSet) -> vk::WriteDescriptorSet<'a> {
        vk::WriteDescriptorSet::default()
            .dst_set(set)
            .dst_binding(self.number)
            .descriptor_type(self.descriptor_type())
    }
}

/// The Vulkan format of a volume of `voxel_type` (binding 0, `Texels::Voxel`):
/// normalised integers read as floats in [0, 1] or [-1, 1]; with `quads`
/// four of them a texel (src/gpu/quads.rs).
pub(crate) fn voxel_format(voxel_type: VoxelType, quads: bool) -> vk::Format {
    use vk::Format as F;
    match (voxel_type, quads) {
        (VoxelType::U8, false) => F::R8_UNORM,
        (VoxelType::U16, false) => F::R16_UNORM,
        (VoxelType::I8, false) => F::R8_SNORM,
        (VoxelType::I16, false) => F::R16_SNORM,
        (VoxelType::F32, false) => F::R32_SFLOAT,
        (VoxelType::U8, true) => F::R8G8B8A8_UNORM,
        (VoxelType::U16, true) => F::R16G16B16A16_UNORM,
        (VoxelType::I8, true) => F::R8G8B8A8_SNORM,
        (VoxelType::I16, true) => F::R16G16B16A16_SNORM,
        (VoxelType::F32, true) => F::R32G32B32A32_SFLOAT,
    }
}

pub(crate) const VOLUME: Binding = Binding {
    number: 0,
    resource: Resource::StorageImage {
        dim: vk::ImageViewType::TYPE_3D,
        texels: Texels::Voxel,
        access: Access::Read,
    },
    only_with: None,
    holds: "the volume's voxels",
};
pub(crate) const TABLE: Binding = Binding {
    number: 1,
    resource: Resource::StorageImage {
        dim: vk::ImageViewType::TYPE_1D,
        texels: Texels::Fixed {
            glsl: "rgba32f",
            format: vk::Format::R32G32B32A32_SFLOAT,
        },
        access: Access::Read,
    },
    only_with: None,
    holds: "the transfer-function table, RGBA per entry",
};
pub(crate) const OUTPUT: Binding = Binding {
    number: 2,
    resource: Resource::StorageImage {
        dim: vk::ImageViewType::TYPE_2D,
        texels: Texels::Fixed {
            glsl: "rgba32f",
            format: vk::Format::R32G32B32A32_SFLOAT,
        },
        // Read too by BRICKED passes, which continue from it.
        access: Access::ReadWrite,
    },
    only_with: None,
    holds: "the rendered image, RGBA per pixel",
};
pub(crate) const UNIFORMS: Binding = Binding {
    number: 3,
    resource: Resource::UniformBuffer,
    only_with: None,
    holds: "the caller's uniform bytes (the ray caster's `RaycastParams`)",
};
pub(crate) const SAMPLE_COUNTS: Binding = Binding {
    number: 4,
    // Written only, but naga rejects write-only storage buffers.
    resource: Resource::StorageBuffer {
        access: Access::ReadWrite,
    },
    only_with: None,
    holds: "the samples each pixel took, a u32 per pixel, row-major",
};
pub(crate) const EMPTY_SPACE: Binding = Binding {
    number: 5,
    resource: Resource::StorageImage {
        dim: vk::ImageViewType::TYPE_3D,
        texels: Texels::Fixed {
            glsl: "r8ui",
            format: vk::Format::R8_UINT,
        },
        access: Access::Read,
    },
    only_with: Some("SKIP_EMPTY"),
    holds: "the empty-space grid: per brick, its distance to the nearest occupied brick",
};
pub(crate) const CLEAR_CELLS: Binding = Binding {
    number: 6,
    resource: Resource::StorageImage {
        dim: vk::ImageViewType::TYPE_3D,
        texels: Texels::Fixed {
            glsl: "r32ui",
            format: vk::Format::R32_UINT,
        },
        access: Access::Read,
    },
    only_with: Some("SKIP_EMPTY"),
    holds: "the clear-cell bits, 4x4x2 cells per texel",
};

pub(crate) const VOLUME_TEXTURE: Binding = Binding {
    number: 7,
    resource: Resource::SampledImage {
        dim: vk::ImageViewType::TYPE_3D,
    },
    only_with: Some("HARDWARE_INTERPOLATION"),
    holds: "the volume's voxels (the image of binding 0), for the device's filter",
};
pub(crate) const VOLUME_SAMPLER: Binding = Binding {
    number: 8,
    resource: Resource::Sampler,
    only_with: Some("HARDWARE_INTERPOLATION"),
    holds: "a trilinear sampler, clamped to the edge",
};

pub(crate) const DEPTHS: Binding = Binding {
    number: 9,
    // Written only, but naga rejects write-only storage buffers.
    resource: Resource::StorageBuffer {
        access: Access::ReadWrite,
    },
    only_with: Some("DEPTH"),
    holds: "each pixel's depth, an f32 per pixel, row-major (+inf: never reached)",
};

pub(crate) const INTERVALS: Binding = Binding {
    number: 10,
    resource: Resource::StorageImage {
        dim: vk::ImageViewType::TYPE_2D,
        texels: Texels::Fixed {
            glsl: "rgba32f",
            format: vk::Format::R32G32B32A32_SFLOAT,
        },
        access: Access::Read,
    },
    only_with: Some("PREINTEGRATED"),
    holds: "the pre-integrated interval table, RGBA per (front, back) entry pair",
};

/// The ray caster's interface (shaders/raycast.comp; src/gpu/testdata/probe.comp
/// declares bindings 0 to 4 alike).
pub(crate) const RAYCAST_BINDINGS: [Binding; 11] = [
    VOLUME,
    TABLE,
    OUTPUT,
    UNIFORMS,
    SAMPLE_COUNTS,
    EMPTY_SPACE,
    CLEAR_CELLS,
    VOLUME_TEXTURE,
    VOLUME_SAMPLER,
    DEPTHS,
    INTERVALS,
];

pub(crate) const KERNEL_INPUT: Binding = Binding {
    number: 0,
    resource: Resource::StorageBuffer {
        access: Access::Read,
    },
    only_with: None,
    holds: "a kernel's input",
};
pub(crate) const KERNEL_OUTPUT: Binding = Binding {
    number: 1,
    // As shaders/correction_bench.comp declares it; a kernel may declare it
    // `writeonly` (src/gpu/testdata/kernel_probe.comp): the descriptor is the same.
    resource: Resource::StorageBuffer {
        access: Access::ReadWrite,
    },
    only_with: None,
    holds: "a kernel's output, zero-filled before the run",
};

/// A kernel's interface (see `Kernel`).
pub(crate) const KERNEL_BINDINGS: [Binding; 2] = [KERNEL_INPUT, KERNEL_OUTPUT];

/// The ray caster's specialization-constant ids (`interface_tests` checks
/// them against shaders/raycast.comp, by name). The workgroup's two are
/// every pipeline's and kernel's (`check`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum SpecId {
    /// local_size_x_id.
    WorkgroupX = 0,
    /// local_size_y_id.
    WorkgroupY = 1,
    /// OVERSAMPLE: N.
    Oversample = 2,
    /// PERSPECTIVE: 0 orthographic, 1 perspective.
    Perspective = 4,
}

impl SpecId {
    /// Every id.
    pub const ALL: [SpecId; 4] = [
        SpecId::WorkgroupX,
        SpecId::WorkgroupY,
        SpecId::Oversample,
        SpecId::Perspective,
    ];

    /// The workgroup's ids, x then y.
    pub const WORKGROUP: [SpecId; 2] = [SpecId::WorkgroupX, SpecId::WorkgroupY];

    /// The shader's name for it: the layout qualifier for the workgroup's,
    /// the constant's name for the others.
    pub fn glsl_name(self) -> &'static str {
        match self {
            SpecId::WorkgroupX => "local_size_x_id",
            SpecId::WorkgroupY => "local_size_y_id",
            SpecId::Oversample => "OVERSAMPLE",
            SpecId::Perspective => "PERSPECTIVE",
        }
    }
}

/// The ray caster's push constants: the first pixel of the tile a dispatch
/// renders, the row stride and padding (`Tile` in shaders/raycast.comp).
pub(crate) const TILE_PUSH_BYTES: u32 = 16;

/// One executable of a pipeline as its driver describes it
/// (`Pipeline::driver_statistics`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExecutableStatistics {
    /// The driver's name for it.
    pub name: String,
    /// The subgroup size it runs with.
    pub subgroup_size: u32,
    /// (name, value), as the driver reports them.
    pub statistics: Vec<(String, f64)>,
}

/// The three handles every compute pipeline owns, destroyed together; null
/// handles (a creation that failed half-way) are no-ops.
pub(crate) struct Handles {
    pub(crate) ctx: Arc<Context>,
    pub(crate) set_layout: vk::DescriptorSetLayout,
    pub(crate) layout: vk::PipelineLayout,
    pub(crate) pipeline: vk::Pipeline,
}

impl Handles {
    /// A set layout of `bindings`, a pipeline
    /// layout with `push_constant_bytes` (0: none) and the compiled pipeline.
    pub(crate) fn build(
        ctx: &Arc<Context>,
        spirv: &[u32],
        spec: &[(u32, u32)],
        bindings: &[Binding],
        push_constant_bytes: u32,
    ) -> Result<Handles> {
        let d = &ctx.device;
        let mut h = Handles {
            ctx: ctx.clone(),
            set_layout: vk::DescriptorSetLayout::null(),
            layout: vk::PipelineLayout::null(),
            pipeline: vk::Pipeline::null(),
        };
        h.set_layout = Pipeline::set_layout(d, bindings)?;
        let layouts = [h.set_layout];
        let ranges = [vk::PushConstantRange {
            stage_flags: vk::ShaderStageFlags::COMPUTE,
            offset: 0,
            size: push_constant_bytes,
        }];
        let mut info = vk::PipelineLayoutCreateInfo::default().set_layouts(&layouts);
        if push_constant_bytes > 0 {
            info = info.push_constant_ranges(&ranges);
        }
        h.layout = unsafe { d.create_pipeline_layout(&info, None) }
            .vk_context("vkCreatePipelineLayout")?;
        let capture = ctx.executable_statistics.is_some();
        h.pipeline = Pipeline::compile(d, spirv, spec, h.layout, capture)?;
        Ok(h)
    }
}

impl Drop for Handles {
    fn drop(&mut self) {
        if !self.ctx.may_destroy() {
            return; // the device may still use it (Context::abandon)
        }
        unsafe {
            let d = &self.ctx.device;
            d.destroy_pipeline(self.pipeline, None);
            d.destroy_pipeline_layout(self.layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// A compute pipeline for the ray caster's interface, ready for `Gpu::dispatch`.
pub struct Pipeline {
    pub(crate) handles: Handles,
    pub(crate) workgroup: [u32; 2],
    /// Whether its layout holds the sampled volume and its sampler.
    pub(crate) interpolation: Interpolation,
}

impl Pipeline {
    /// The workgroup size (local_size_x, local_size_y) it was specialised with.
    pub fn workgroup(&self) -> [u32; 2] {
        self.workgroup
    }

    /// Device memory owned by the pipeline: none that Vulkan reports, so 0.
    pub fn device_bytes(&self) -> u64 {
        0
    }

    pub(crate) fn ctx(&self) -> &Arc<Context> {
        &self.handles.ctx
    }

    /// The driver's statistics of the compiled code, per executable
    /// (VK_KHR_pipeline_executable_properties: registers, spills,
    /// instructions, as the driver names them); `None` where the device
    /// lacks the extension.
    pub fn driver_statistics(&self) -> Result<Option<Vec<ExecutableStatistics>>> {
        let ctx = &self.handles.ctx;
        let Some(khr) = &ctx.executable_statistics else {
            return Ok(None);
        };
        let text = |s: std::result::Result<&std::ffi::CStr, _>| {
            s.map(|c: &std::ffi::CStr| c.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        let info = vk::PipelineInfoKHR::default().pipeline(self.handles.pipeline);
        let executables = unsafe { khr.get_pipeline_executable_properties(&info) }
            .vk_context("vkGetPipelineExecutablePropertiesKHR")?;
        let mut all = Vec::with_capacity(executables.len());
        for (index, executable) in (0u32..).zip(&executables) {
            let which = vk::PipelineExecutableInfoKHR::default()
                .pipeline(self.handles.pipeline)
                .executable_index(index);
            let statistics = unsafe { khr.get_pipeline_executable_statistics(&which) }
                .vk_context("vkGetPipelineExecutableStatisticsKHR")?;
            let statistics = statistics
                .iter()
                .map(|s| {
                    let value = unsafe {
                        match s.format {
                            vk::PipelineExecutableStatisticFormatKHR::BOOL32 => s.value.b32 as f64,
                            vk::PipelineExecutableStatisticFormatKHR::INT64 => s.value.i64 as f64,
                            vk::PipelineExecutableStatisticFormatKHR::UINT64 => s.value.u64 as f64,
                            _ => s.value.f64,
                        }
                    };
                    (text(s.name_as_c_str()), value)
                })
                .collect();
            all.push(ExecutableStatistics {
                name: text(executable.name_as_c_str()),
                subgroup_size: executable.subgroup_size,
                statistics,
            });
        }
        Ok(Some(all))
    }

    pub(crate) fn new(
        ctx: &Arc<Context>,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: [u32; 2],
    ) -> Result<Pipeline> {
        Self::with_interpolation(ctx, spirv, spec, workgroup, Interpolation::Exact)
    }

    /// `new` for a module of `interpolation`: its set layout holds bindings
    /// 7 and 8 (the sampled volume and its sampler) only for `Hardware`,
    /// since a layout's sampler must be written before a dispatch.
    pub(crate) fn with_interpolation(
        ctx: &Arc<Context>,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: [u32; 2],
        interpolation: Interpolation,
    ) -> Result<Pipeline> {
        let spec = check(ctx, spirv, spec, &workgroup)?;
        let filtered = interpolation == Interpolation::Hardware;
        let bindings: Vec<Binding> = RAYCAST_BINDINGS
            .into_iter()
            .filter(|b| filtered || b.only_with != Some("HARDWARE_INTERPOLATION"))
            .collect();
        let handles = Handles::build(ctx, spirv, &spec, &bindings, TILE_PUSH_BYTES)?;
        Ok(Pipeline {
            handles,
            workgroup,
            interpolation,
        })
    }

    /// A descriptor set layout of `bindings`, one descriptor each.
    pub(crate) fn set_layout(
        d: &ash::Device,
        bindings: &[Binding],
    ) -> Result<vk::DescriptorSetLayout> {
        let bindings: Vec<_> = bindings
            .iter()
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b.number)
                    .descriptor_type(b.descriptor_type())
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
        unsafe { d.create_descriptor_set_layout(&info, None) }
            .vk_context("vkCreateDescriptorSetLayout")
    }

    /// The pipeline for `spirv`'s `main` with `spec` (as returned by `check`)
    /// and `layout`; with `capture`, the driver keeps its statistics.
    pub(crate) fn compile(
        d: &ash::Device,
        spirv: &[u32],
        spec: &[(u32, u32)],
        layout: vk::PipelineLayout,
        capture: bool,
    ) -> Result<vk::Pipeline> {
        let info = vk::ShaderModuleCreateInfo::default().code(spirv);
        let module =
            unsafe { d.create_shader_module(&info, None) }.vk_context("vkCreateShaderModule")?;
        let entries: Vec<_> = (0u32..)
            .zip(spec)
            .map(|(i, &(id, _))| vk::SpecializationMapEntry {
                constant_id: id,
                offset: 4 * i,
                size: 4,
            })
            .collect();
        let data: Vec<u8> = spec.iter().flat_map(|&(_, v)| v.to_ne_bytes()).collect();
        let specialization = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(&data);
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module)
            .name(c"main")
            .specialization_info(&specialization);
        let flags = match capture {
            true => vk::PipelineCreateFlags::CAPTURE_STATISTICS_KHR,
            false => vk::PipelineCreateFlags::empty(),
        };
        let info = [vk::ComputePipelineCreateInfo::default()
            .flags(flags)
            .stage(stage)
            .layout(layout)];
        let created = unsafe { d.create_compute_pipelines(vk::PipelineCache::null(), &info, None) };
        // The module is only needed while the pipeline is created.
        unsafe { d.destroy_shader_module(module, None) };
        match created {
            Ok(pipelines) => Ok(pipelines[0]),
            Err((pipelines, result)) => {
                for pipeline in pipelines {
                    unsafe { d.destroy_pipeline(pipeline, None) };
                }
                Err(result).vk_context("vkCreateComputePipelines")
            }
        }
    }
}

/// Checks the SPIR-V header and the workgroup against the device limits; returns
/// `spec` with the workgroup size added where the caller left it out. `workgroup`
/// is [x, y] or [x] (y = 1), specialisation constants `SpecId::WORKGROUP`.
pub(crate) fn check(
    ctx: &Context,
    spirv: &[u32],
    spec: &[(u32, u32)],
    workgroup: &[u32],
) -> Result<Vec<(u32, u32)>> {
    if spirv.first() != Some(&0x0723_0203) {
        return Err(Error::input("not SPIR-V: missing magic number 0x07230203"));
    }
    let l = &ctx.limits;
    let (x, y) = (workgroup[0], workgroup.get(1).copied().unwrap_or(1));
    if x == 0 || y == 0 {
        return Err(Error::input(format!("workgroup {x}x{y} has a zero side")));
    }
    if x > l.max_compute_work_group_size[0]
        || y > l.max_compute_work_group_size[1]
        || x as u64 * y as u64 > l.max_compute_work_group_invocations as u64
    {
        return Err(Error::Unsupported(format!(
            "workgroup {x}x{y} exceeds maxComputeWorkGroupSize {:?} / \
             maxComputeWorkGroupInvocations {}",
            l.max_compute_work_group_size, l.max_compute_work_group_invocations
        )));
    }
    let mut spec = spec.to_vec();
    for (id, &value) in SpecId::WORKGROUP
        .map(|id| id as u32)
        .into_iter()
        .zip(workgroup)
    {
        match spec.iter().find(|&&(i, _)| i == id) {
            None => spec.push((id, value)),
            Some(&(_, v)) if v == value => {}
            Some(&(_, v)) => {
                return Err(Error::input(format!(
                    "specialisation constant {id} is {v} but the workgroup says {value}"
                )))
            }
        }
    }
    for (n, &(id, _)) in spec.iter().enumerate() {
        if spec[..n].iter().any(|&(i, _)| i == id) {
            return Err(Error::input(format!(
                "specialisation constant {id} given twice"
            )));
        }
    }
    Ok(spec)
}
