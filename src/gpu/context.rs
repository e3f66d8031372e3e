//! Instance (with the optional validation messenger), device choice, and the
//! logical device with its one compute queue.

use std::ffi::{c_void, CStr};
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use ash::vk;

use super::options::{DeviceSelector, GpuOptions, Validation};
use crate::error::VkContext;
use crate::{Error, Result};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// A Vulkan physical device, as reported by the driver.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DeviceInfo {
    /// Position in the loader's device list (what `DeviceSelector::Index` means).
    pub index: usize,
    /// deviceName, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub name: String,
    /// "discrete", "integrated", "virtual", "cpu" or "other".
    pub device_type: String,
    /// VkPhysicalDeviceDriverProperties::driverName; empty when unavailable.
    pub driver_name: String,
    /// VkPhysicalDeviceDriverProperties::driverInfo; empty when unavailable.
    pub driver_info: String,
    /// The device's Vulkan version, e.g. "1.3.230".
    pub api_version: String,
    /// PCI vendor id (0x10de NVIDIA, 0x10005 Mesa).
    pub vendor_id: u32,
    /// Vendor-specific device id.
    pub device_id: u32,
    /// Whether a queue family has COMPUTE (voxcast needs nothing else).
    pub has_compute_queue: bool,
    /// The limits voxcast sizes its work by.
    pub limits: DeviceLimits,
}

/// The device limits and features voxcast depends on (what `voxcast devices
/// --json` lists): volume and image sides, buffer ranges, allocation size,
/// dispatch size, timestamps.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DeviceLimits {
    /// maxImageDimension3D: the longest volume axis.
    pub max_image_dimension_3d: u32,
    /// maxImageDimension2D: the longest image side.
    pub max_image_dimension_2d: u32,
    /// maxImageDimension1D: the longest transfer-function table.
    pub max_image_dimension_1d: u32,
    /// maxUniformBufferRange.
    pub max_uniform_buffer_range: u32,
    /// maxStorageBufferRange: caps one sample-count buffer.
    pub max_storage_buffer_range: u32,
    /// maxMemoryAllocationSize (advice: several drivers allow more).
    pub max_memory_allocation_size: u64,
    /// The largest DEVICE_LOCAL heap, bytes.
    pub device_local_heap_bytes: u64,
    /// maxComputeWorkGroupCount.
    pub max_compute_work_group_count: [u32; 3],
    /// maxComputeWorkGroupInvocations.
    pub max_compute_work_group_invocations: u32,
    /// timestampPeriod, nanoseconds a tick.
    pub timestamp_period_ns: f32,
    /// The compute queue family's timestampValidBits (0: no GPU timing).
    pub timestamp_valid_bits: u32,
    /// shaderStorageImageExtendedFormats: 8- and 16-bit volumes.
    pub storage_image_extended_formats: bool,
    /// VK_KHR_portability_subset: a layered implementation (MoltenVK).
    pub portability_subset: bool,
    /// VK_KHR_pipeline_executable_properties with pipelineExecutableInfo:
    /// the driver reports its compiled code's statistics (registers, spills).
    pub executable_statistics: bool,
    /// Displays the device drives directly (VK_KHR_display); None where the
    /// driver cannot tell.
    pub displays: Option<u32>,
}

impl DeviceInfo {
    /// A CPU implementation (lavapipe, SwiftShader): right for tests, no
    /// measure of a GPU.
    pub fn is_cpu(&self) -> bool {
        self.device_type == "cpu"
    }

    /// Whether a display watchdog may end long submissions: where the device
    /// drives a display, or may (the driver cannot tell, and it is no CPU).
    pub fn may_drive_a_display(&self) -> bool {
        match self.limits.displays {
            Some(n) => n > 0,
            None => !self.is_cpu(),
        }
    }
}

/// Owns the loader, instance and messenger; `Drop` destroys messenger, then instance.
pub(crate) struct Instance {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    debug: Option<Messenger>,
    /// ERROR messages from the layer; on the heap so its address stays fixed for the
    /// callback, shared so tests can still read it after the instance is gone.
    pub errors: Arc<Mutex<Vec<String>>>,
    /// Set where the device is abandoned (`Context::abandon`): the instance
    /// must outlive it, so it is not destroyed either.
    leak: bool,
    /// VK_KHR_display is enabled: devices can say which displays they drive.
    display: bool,
}

/// The validation layer's messenger and the extension functions that destroy it.
struct Messenger {
    loader: ash::ext::debug_utils::Instance,
    messenger: vk::DebugUtilsMessengerEXT,
}

/// One enumerated physical device, with what device creation needs.
pub(crate) struct Candidate {
    pub physical: vk::PhysicalDevice,
    pub info: DeviceInfo,
    /// A queue family with COMPUTE (graphics+compute preferred: its image
    /// transfer granularity is always 1x1x1).
    pub family: Option<u32>,
    pub max_allocation: u64,
}

impl Instance {
    pub fn new(validation: &Validation) -> Result<Instance> {
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::NoLoader(e.to_string()))?;
        let version = unsafe { entry.try_enumerate_instance_version() }
            .vk_context("vkEnumerateInstanceVersion")?
            .unwrap_or(vk::API_VERSION_1_0);
        if version < vk::API_VERSION_1_1 {
            return Err(Error::Unsupported(format!(
                "the Vulkan loader offers API {}, voxcast needs 1.1",
                version_string(version)
            )));
        }
        let api = version.min(vk::API_VERSION_1_3);
        let layers =
            unsafe { entry.enumerate_instance_layer_properties() }.vk_context("listing layers")?;
        let has_layer = layers
            .iter()
            .any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER));
        let enable = match validation {
            Validation::Off => false,
            Validation::Auto => has_layer,
            Validation::Required if has_layer => true,
            Validation::Required => {
                return Err(Error::Unsupported(
                    "validation was required but VK_LAYER_KHRONOS_validation is not installed \
                     (install vulkan-validationlayers)"
                        .into(),
                ))
            }
        };

        let errors = Arc::new(Mutex::new(Vec::new()));
        let mut messenger_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                    | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(on_message))
            .user_data(Arc::as_ptr(&errors) as *mut c_void);
        let app = vk::ApplicationInfo::default()
            .application_name(c"voxcast")
            .engine_name(c"voxcast")
            .api_version(api);
        let layer_names = [VALIDATION_LAYER.as_ptr()];
        let available = unsafe { entry.enumerate_instance_extension_properties(None) }
            .vk_context("listing instance extensions")?;
        let has = |name: &CStr| {
            available
                .iter()
                .any(|e| e.extension_name_as_c_str() == Ok(name))
        };
        let mut extension_names = Vec::new();
        let mut flags = vk::InstanceCreateFlags::empty();
        // Without it the loader hides portability drivers (MoltenVK on macOS).
        if has(ash::khr::portability_enumeration::NAME) {
            extension_names.push(ash::khr::portability_enumeration::NAME.as_ptr());
            flags |= vk::InstanceCreateFlags::ENUMERATE_PORTABILITY_KHR;
        }
        // To ask whether a device drives a display (DeviceLimits::displays).
        let display = has(ash::khr::display::NAME) && has(ash::khr::surface::NAME);
        if display {
            extension_names.push(ash::khr::surface::NAME.as_ptr());
            extension_names.push(ash::khr::display::NAME.as_ptr());
        }
        if enable {
            extension_names.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        let mut create = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .flags(flags)
            .enabled_extension_names(&extension_names);
        if enable {
            // Chained messenger: instance creation and destruction are validated too.
            create = create
                .enabled_layer_names(&layer_names)
                .push_next(&mut messenger_info);
        }
        let instance =
            match unsafe { entry.create_instance(&create, None) } {
                // The loader's answer when it finds no driver at all.
                Err(vk::Result::ERROR_INCOMPATIBLE_DRIVER) => return Err(Error::NoDevice(
                    "the Vulkan loader found no driver (install one: scripts/setup.sh installs \
                     lavapipe; VK_DRIVER_FILES selects a driver file)"
                        .into(),
                )),
                result => result.vk_context("vkCreateInstance")?,
            };
        let mut owner = Instance {
            entry,
            instance,
            debug: None,
            errors,
            leak: false,
            display,
        };
        if enable {
            let loader = ash::ext::debug_utils::Instance::new(&owner.entry, &owner.instance);
            let messenger = unsafe { loader.create_debug_utils_messenger(&messenger_info, None) }
                .vk_context("vkCreateDebugUtilsMessengerEXT")?;
            owner.debug = Some(Messenger { loader, messenger });
        }
        Ok(owner)
    }

    pub fn validation_enabled(&self) -> bool {
        self.debug.is_some()
    }

    pub fn take_errors(&self) -> Vec<String> {
        std::mem::take(&mut *self.errors.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// All physical devices, in the loader's order (the order `Index` refers to).
    pub fn candidates(&self) -> Result<Vec<Candidate>> {
        let physicals = unsafe { self.instance.enumerate_physical_devices() }
            .vk_context("vkEnumeratePhysicalDevices")?;
        let mut out = Vec::with_capacity(physicals.len());
        for (index, &physical) in physicals.iter().enumerate() {
            out.push(self.describe(index, physical)?);
        }
        Ok(out)
    }

    fn describe(&self, index: usize, physical: vk::PhysicalDevice) -> Result<Candidate> {
        let i = &self.instance;
        let base = unsafe { i.get_physical_device_properties(physical) };
        let extensions = unsafe { i.enumerate_device_extension_properties(physical) }
            .vk_context("vkEnumerateDeviceExtensionProperties")?;
        let has_driver_props = base.api_version >= vk::API_VERSION_1_2
            || extensions
                .iter()
                .any(|e| e.extension_name_as_c_str() == Ok(ash::khr::driver_properties::NAME));
        // Chain only structs the device knows (1.1 core for maintenance3).
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let mut maintenance3 = vk::PhysicalDeviceMaintenance3Properties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default();
        if has_driver_props {
            props2 = props2.push_next(&mut driver);
        }
        if base.api_version >= vk::API_VERSION_1_1 {
            props2 = props2.push_next(&mut maintenance3);
        }
        unsafe { i.get_physical_device_properties2(physical, &mut props2) };
        let props = props2.properties;

        let device_type = match props.device_type {
            vk::PhysicalDeviceType::DISCRETE_GPU => "discrete",
            vk::PhysicalDeviceType::INTEGRATED_GPU => "integrated",
            vk::PhysicalDeviceType::VIRTUAL_GPU => "virtual",
            vk::PhysicalDeviceType::CPU => "cpu",
            _ => "other",
        };
        let text = |s: std::result::Result<&CStr, _>| {
            s.map(|c: &CStr| c.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        let (driver_name, driver_info) = if has_driver_props {
            (
                text(driver.driver_name_as_c_str()),
                text(driver.driver_info_as_c_str()),
            )
        } else {
            (String::new(), String::new())
        };
        let families = unsafe { i.get_physical_device_queue_family_properties(physical) };
        let has = |f: &vk::QueueFamilyProperties, flags| f.queue_flags.contains(flags);
        let pick = |flags| families.iter().position(|f| has(f, flags));
        let family = pick(vk::QueueFlags::COMPUTE | vk::QueueFlags::GRAPHICS)
            .or_else(|| pick(vk::QueueFlags::COMPUTE))
            .map(|f| f as u32);
        let max_allocation = match maintenance3.max_memory_allocation_size {
            0 => u64::MAX,
            n => n,
        };
        let memory = unsafe { i.get_physical_device_memory_properties(physical) };
        let device_local_heap_bytes = memory.memory_heaps[..memory.memory_heap_count as usize]
            .iter()
            .filter(|h| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
            .map(|h| h.size)
            .max()
            .unwrap_or(0);
        let features = unsafe { i.get_physical_device_features(physical) };
        let portability_subset = extensions
            .iter()
            .any(|e| e.extension_name_as_c_str() == Ok(ash::khr::portability_subset::NAME));
        let executable_statistics = base.api_version >= vk::API_VERSION_1_1
            && extensions.iter().any(|e| {
                e.extension_name_as_c_str() == Ok(ash::khr::pipeline_executable_properties::NAME)
            })
            && {
                let mut info = vk::PhysicalDevicePipelineExecutablePropertiesFeaturesKHR::default();
                let mut features2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut info);
                unsafe { i.get_physical_device_features2(physical, &mut features2) };
                info.pipeline_executable_info == vk::TRUE
            };
        // Not asked of CPU devices: they drive no display, and lavapipe's
        // driver lacks the call (the loader warns).
        let displays = match self.display && props.device_type != vk::PhysicalDeviceType::CPU {
            true => {
                let khr = ash::khr::display::Instance::new(&self.entry, i);
                unsafe { khr.get_physical_device_display_properties(physical) }
                    .ok()
                    .map(|d| d.len() as u32)
            }
            false => None,
        };
        let l = &props.limits;
        let limits = DeviceLimits {
            max_image_dimension_3d: l.max_image_dimension3_d,
            max_image_dimension_2d: l.max_image_dimension2_d,
            max_image_dimension_1d: l.max_image_dimension1_d,
            max_uniform_buffer_range: l.max_uniform_buffer_range,
            max_storage_buffer_range: l.max_storage_buffer_range,
            max_memory_allocation_size: max_allocation,
            device_local_heap_bytes,
            max_compute_work_group_count: l.max_compute_work_group_count,
            max_compute_work_group_invocations: l.max_compute_work_group_invocations,
            timestamp_period_ns: l.timestamp_period,
            timestamp_valid_bits: family.map_or(0, |f| families[f as usize].timestamp_valid_bits),
            storage_image_extended_formats: features.shader_storage_image_extended_formats
                == vk::TRUE,
            portability_subset,
            executable_statistics,
            displays,
        };
        Ok(Candidate {
            physical,
            info: DeviceInfo {
                index,
                name: text(props.device_name_as_c_str()),
                device_type: device_type.into(),
                driver_name,
                driver_info,
                api_version: version_string(props.api_version),
                vendor_id: props.vendor_id,
                device_id: props.device_id,
                has_compute_queue: family.is_some(),
                limits,
            },
            family,
            max_allocation,
        })
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if self.leak {
            return;
        }
        unsafe {
            if let Some(Messenger { loader, messenger }) = self.debug.take() {
                loader.destroy_debug_utils_messenger(messenger, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// Validation layer callback: errors are recorded and printed, warnings printed.
#[deny(unsafe_op_in_unsafe_fn)]
unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the layer passes null or callback data valid for this call,
    // whose message is null or a NUL-terminated string.
    let message = unsafe { data.as_ref().and_then(|d| d.message_as_c_str()) };
    let text = message
        .map(|m| m.to_string_lossy().into_owned())
        .unwrap_or_default();
    let error = severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR);
    let kind = if error { "error" } else { "warning" };
    // Never panic here (unwinding out of an extern fn aborts): ignore stderr failures.
    let _ = writeln!(
        std::io::stderr(),
        "voxcast: Vulkan validation {kind}: {text}"
    );
    // SAFETY: `user` is null or the `Mutex` of `Instance::errors`, which the
    // instance keeps alive until it has destroyed the messenger and itself.
    let errors = unsafe { (user as *const Mutex<Vec<String>>).as_ref() };
    if let (true, Some(errors)) = (error, errors) {
        if let Ok(mut errors) = errors.lock() {
            errors.push(text);
        }
    }
    vk::FALSE
}

/// "1.3.230" from a packed Vulkan version.
fn version_string(v: u32) -> String {
    let (major, minor, patch) = (
        vk::api_version_major(v),
        vk::api_version_minor(v),
        vk::api_version_patch(v),
    );
    format!("{major}.{minor}.{patch}")
}

/// The order of preference of device types, best first: a discrete GPU
/// before an integrated one, and both before a CPU driver such as lavapipe.
pub const DEVICE_TYPE_PREFERENCE: [&str; 5] = ["discrete", "integrated", "virtual", "cpu", "other"];

/// The device voxcast picks without a selector: the first of the most
/// preferred type (DEVICE_TYPE_PREFERENCE) with a compute queue.
pub fn automatic_choice(devices: &[DeviceInfo]) -> Option<usize> {
    let rank = |d: &DeviceInfo| {
        DEVICE_TYPE_PREFERENCE
            .iter()
            .position(|t| *t == d.device_type)
            .unwrap_or(DEVICE_TYPE_PREFERENCE.len())
    };
    devices
        .iter()
        .enumerate()
        .filter(|(_, d)| d.has_compute_queue)
        .min_by_key(|(_, d)| rank(d))
        .map(|(i, _)| i)
}

/// The device `selector` picks among `devices`, or the automatic choice
/// without one; an error lists the devices where none matches.
pub fn choose(devices: &[DeviceInfo], selector: Option<&DeviceSelector>) -> Result<usize> {
    if devices.is_empty() {
        return Err(Error::NoDevice(
            "the loader found no Vulkan devices (install a driver, e.g. mesa-vulkan-drivers)"
                .into(),
        ));
    }
    let found = match selector {
        None => {
            return automatic_choice(devices)
                .ok_or_else(|| Error::NoDevice("no device has a compute queue".into()));
        }
        Some(DeviceSelector::Index(i)) => devices.get(*i).map(|_| *i),
        Some(DeviceSelector::Name(name)) => {
            let name = name.to_lowercase();
            devices
                .iter()
                .position(|c| c.name.to_lowercase().contains(&name))
        }
    };
    let list = || {
        let rows: Vec<String> = devices
            .iter()
            .map(|c| format!("{}: {} ({})", c.index, c.name, c.device_type))
            .collect();
        rows.join(", ")
    };
    match found {
        Some(i) if devices[i].has_compute_queue => Ok(i),
        Some(i) => Err(Error::NoDevice(format!(
            "device {i} ({}) has no compute queue",
            devices[i].name
        ))),
        None => Err(Error::NoDevice(format!(
            "no device matches {}; available: {}",
            match selector {
                Some(DeviceSelector::Index(i)) => format!("index {i}"),
                Some(DeviceSelector::Name(name)) => format!("name '{name}'"),
                None => "the automatic choice".into(),
            },
            list()
        ))),
    }
}

/// The logical device and everything about it the other modules consult.
/// `Drop` waits for the device, destroys it, then the instance (field order).
pub(crate) struct Context {
    pub device: ash::Device,
    pub physical: vk::PhysicalDevice,
    pub queue: vk::Queue,
    pub queue_family: u32,
    pub limits: vk::PhysicalDeviceLimits,
    pub memory: vk::PhysicalDeviceMemoryProperties,
    pub max_allocation: u64,
    /// The queue family's timestampValidBits (0: no timestamps).
    pub timestamp_bits: u32,
    /// shaderStorageImageExtendedFormats: needed for r8 / r16 storage images.
    pub extended_formats: bool,
    pub info: DeviceInfo,
    /// The longest wait for one submission (`GpuOptions::fence_timeout`).
    pub fence_timeout: Duration,
    /// VK_KHR_pipeline_executable_properties, where enabled: pipelines
    /// capture their statistics (`Pipeline::driver_statistics`).
    pub executable_statistics: Option<ash::khr::pipeline_executable_properties::Device>,
    /// Set when a submission timed out: the device may still be using any
    /// handle, so none is destroyed (they are left to the process's end).
    abandoned: AtomicBool,
    pub instance: Instance,
}

impl Context {
    pub fn new(options: &GpuOptions) -> Result<Context> {
        let instance = Instance::new(&options.validation)?;
        let mut candidates = instance.candidates()?;
        let infos: Vec<DeviceInfo> = candidates.iter().map(|c| c.info.clone()).collect();
        let chosen = candidates.swap_remove(choose(&infos, options.device.as_ref())?);
        let family = chosen.family.unwrap_or_default(); // choose() checked it is Some
        let i = &instance.instance;
        let supported = unsafe { i.get_physical_device_features(chosen.physical) };
        // Enable only what the device has; uses of the missing ones fail later, by name.
        let features = vk::PhysicalDeviceFeatures {
            shader_storage_image_extended_formats: supported.shader_storage_image_extended_formats,
            shader_storage_image_read_without_format: supported
                .shader_storage_image_read_without_format,
            shader_storage_image_write_without_format: supported
                .shader_storage_image_write_without_format,
            ..Default::default()
        };
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        // A portability-subset device must be created with the extension enabled.
        let limits = &chosen.info.limits;
        let mut extensions = Vec::new();
        if limits.portability_subset {
            extensions.push(ash::khr::portability_subset::NAME.as_ptr());
        }
        let mut executable_info =
            vk::PhysicalDevicePipelineExecutablePropertiesFeaturesKHR::default()
                .pipeline_executable_info(true);
        let mut create = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_features(&features);
        if limits.executable_statistics {
            extensions.push(ash::khr::pipeline_executable_properties::NAME.as_ptr());
            create = create.push_next(&mut executable_info);
        }
        let create = create.enabled_extension_names(&extensions);
        let device = unsafe { i.create_device(chosen.physical, &create, None) }
            .vk_context("vkCreateDevice")?;
        let props = unsafe { i.get_physical_device_properties(chosen.physical) };
        let families = unsafe { i.get_physical_device_queue_family_properties(chosen.physical) };
        let executable_statistics = chosen
            .info
            .limits
            .executable_statistics
            .then(|| ash::khr::pipeline_executable_properties::Device::new(i, &device));
        Ok(Context {
            executable_statistics,
            queue: unsafe { device.get_device_queue(family, 0) },
            device,
            physical: chosen.physical,
            queue_family: family,
            limits: props.limits,
            memory: unsafe { i.get_physical_device_memory_properties(chosen.physical) },
            max_allocation: chosen.max_allocation,
            timestamp_bits: families[family as usize].timestamp_valid_bits,
            extended_formats: features.shader_storage_image_extended_formats == vk::TRUE,
            info: chosen.info,
            fence_timeout: options.fence_timeout,
            abandoned: AtomicBool::new(false),
            instance,
        })
    }

    /// Gives the device up after a timed-out submission (see `abandoned`).
    pub fn abandon(&self) {
        self.abandoned.store(true, Ordering::SeqCst);
    }

    /// Whether handles may be destroyed: no submission was abandoned.
    pub fn may_destroy(&self) -> bool {
        !self.abandoned.load(Ordering::SeqCst)
    }

    /// Fails with Unsupported unless `format` has `features` with optimal tiling.
    pub fn check_format(
        &self,
        format: vk::Format,
        features: vk::FormatFeatureFlags,
        what: &str,
    ) -> Result<()> {
        let props = unsafe {
            self.instance
                .instance
                .get_physical_device_format_properties(self.physical, format)
        };
        if props.optimal_tiling_features.contains(features) {
            Ok(())
        } else {
            Err(Error::Unsupported(format!(
                "{what}: format {format:?} lacks {features:?} (has {:?})",
                props.optimal_tiling_features
            )))
        }
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        if !self.may_destroy() {
            // Waiting could hang, destroying under a running device is
            // undefined: leak device and instance alike.
            self.instance.leak = true;
            return;
        }
        unsafe {
            // Nothing may be in flight when the device goes; errors here have no one to go to.
            let _ = self.device.device_wait_idle();
            self.device.destroy_device(None);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device(index: usize, device_type: &str, has_compute_queue: bool) -> DeviceInfo {
        let mut info = crate::testing::gpu().info().clone();
        info.index = index;
        info.device_type = device_type.into();
        info.has_compute_queue = has_compute_queue;
        info
    }

    /// A discrete GPU wins over lavapipe listed first; a device without a
    /// compute queue is never chosen.
    #[test]
    fn automatic_choice_prefers_gpus_with_compute() {
        let cpu_first = [device(0, "cpu", true), device(1, "discrete", true)];
        assert_eq!(automatic_choice(&cpu_first), Some(1));
        let no_compute = [device(0, "discrete", false), device(1, "cpu", true)];
        assert_eq!(automatic_choice(&no_compute), Some(1));
        assert_eq!(choose(&no_compute, None).unwrap(), 1);
        let by_index = choose(&no_compute, Some(&DeviceSelector::Index(0)));
        assert!(matches!(by_index, Err(Error::NoDevice(m)) if m.contains("no compute queue")));
        assert_eq!(automatic_choice(&[device(0, "discrete", false)]), None);
    }
}
