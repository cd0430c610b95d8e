//! Vulkan types under their C names, so that cbindgen writes `VkInstance` etc. and the header
//! takes them from <vulkan/vulkan.h> (cbindgen.toml excludes these aliases from export).
#![allow(non_camel_case_types)]

use ash::vk;

pub type VkInstance = vk::Instance;
pub type VkPhysicalDevice = vk::PhysicalDevice;
pub type VkDevice = vk::Device;
pub type VkQueue = vk::Queue;
pub type VkBuffer = vk::Buffer;
pub type VkFence = vk::Fence;
/// Nullable, as in C.
pub type PFN_vkGetInstanceProcAddr = Option<vk::PFN_vkGetInstanceProcAddr>;
