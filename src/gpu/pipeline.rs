//! The shader interfaces (the ray caster's and the kernels') and the compute
//! pipelines built for them: descriptor set layout, shader module and
//! specialisation constants.

use std::sync::Arc;

use ash::vk;

use super::context::Context;
use crate::error::VkContext;
use crate::{Error, Result};

/// The shader interface, set 0, compute stage. Keep in sync with shaders/raycast.comp
/// (and src/gpu/testdata/probe.comp, which uses bindings 0 to 4).
pub(crate) const RAYCAST_BINDINGS: [vk::DescriptorType; 7] = [
    vk::DescriptorType::STORAGE_IMAGE, // 0: volume, 3D, R8_UNORM / R16_UNORM / R32_SFLOAT
    vk::DescriptorType::STORAGE_IMAGE, // 1: transfer function table, 1D, RGBA32F
    vk::DescriptorType::STORAGE_IMAGE, // 2: output, 2D, RGBA32F, written by the shader
    vk::DescriptorType::UNIFORM_BUFFER, // 3: the caller's uniform bytes
    vk::DescriptorType::STORAGE_BUFFER, // 4: per-pixel sample counts, u32, written
    vk::DescriptorType::STORAGE_IMAGE, // 5: empty-space grid, 3D, R8_UINT, read (SKIP_EMPTY)
    vk::DescriptorType::STORAGE_IMAGE, // 6: clear-cell bits, 3D, R32_UINT, read (SKIP_EMPTY)
];

/// The kernel interface, set 0, compute stage: 0 input (readonly), 1 output; std430.
pub(crate) const KERNEL_BINDINGS: [vk::DescriptorType; 2] = [vk::DescriptorType::STORAGE_BUFFER; 2];

/// The ray caster's push constants: the first pixel of the tile a dispatch
/// renders (`Tile` in shaders/raycast.comp).
pub(crate) const TILE_PUSH_BYTES: u32 = 16;

/// A descriptor write to `binding` of `set`, whose layout has one descriptor
/// of each of `types` (the caller adds the image or buffer info).
pub(crate) fn descriptor_write<'a>(
    set: vk::DescriptorSet,
    types: &[vk::DescriptorType],
    binding: u32,
) -> vk::WriteDescriptorSet<'a> {
    vk::WriteDescriptorSet::default()
        .dst_set(set)
        .dst_binding(binding)
        .descriptor_type(types[binding as usize])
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
    /// A set layout with one descriptor of each of `bindings`, a pipeline
    /// layout with `push_constant_bytes` (0: none) and the compiled pipeline.
    pub(crate) fn build(
        ctx: &Arc<Context>,
        spirv: &[u32],
        spec: &[(u32, u32)],
        bindings: &[vk::DescriptorType],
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
        h.pipeline = Pipeline::compile(d, spirv, spec, h.layout)?;
        Ok(h)
    }
}

impl Drop for Handles {
    fn drop(&mut self) {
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

    pub(crate) fn new(
        ctx: &Arc<Context>,
        spirv: &[u32],
        spec: &[(u32, u32)],
        workgroup: [u32; 2],
    ) -> Result<Pipeline> {
        let spec = check(ctx, spirv, spec, &workgroup)?;
        let handles = Handles::build(ctx, spirv, &spec, &RAYCAST_BINDINGS, TILE_PUSH_BYTES)?;
        Ok(Pipeline { handles, workgroup })
    }

    /// A descriptor set layout with one descriptor of each type at bindings 0, 1, ...
    pub(crate) fn set_layout(
        d: &ash::Device,
        types: &[vk::DescriptorType],
    ) -> Result<vk::DescriptorSetLayout> {
        let bindings: Vec<_> = (0u32..)
            .zip(types.iter().copied())
            .map(|(binding, ty)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(binding)
                    .descriptor_type(ty)
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
        unsafe { d.create_descriptor_set_layout(&info, None) }
            .vk_context("vkCreateDescriptorSetLayout")
    }

    /// The pipeline for `spirv`'s `main` with `spec` (as returned by `check`) and `layout`.
    pub(crate) fn compile(
        d: &ash::Device,
        spirv: &[u32],
        spec: &[(u32, u32)],
        layout: vk::PipelineLayout,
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
        let info = [vk::ComputePipelineCreateInfo::default()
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
/// is [x, y] or [x] (y = 1); `workgroup[i]` is specialisation constant id `i`.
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
    for (id, &value) in (0u32..).zip(workgroup) {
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
