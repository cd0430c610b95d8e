/*
 * A host that owns its Vulkan device (validation on), attaches las-vk to it, generates a
 * chair with the bundled model, and reads the returned vertex and index buffers back with
 * its own copy commands, checking them against the host arrays.
 *
 *   cc -I include examples/c/attach_chair.c -L target/release -llas_vk -lvulkan -lm
 *   ./a.out [steps] [sdf_steps]        (defaults 50 and 20)
 *
 * Exit status 0 only if everything checks out and the validation layer said nothing.
 */
#include <las_vk.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int validation_messages = 0;

static VKAPI_ATTR VkBool32 VKAPI_CALL on_message(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                 VkDebugUtilsMessageTypeFlagsEXT types,
                                                 const VkDebugUtilsMessengerCallbackDataEXT *data, void *user) {
    (void)severity;
    (void)types;
    (void)user;
    fprintf(stderr, "validation: %s\n", data->pMessage);
    validation_messages++;
    return VK_FALSE;
}

#define CHECK_VK(call)                                                              \
    do {                                                                            \
        VkResult r_ = (call);                                                       \
        if (r_ != VK_SUCCESS) {                                                     \
            fprintf(stderr, "error: %s returned VkResult %d\n", #call, (int)r_);    \
            exit(1);                                                                \
        }                                                                           \
    } while (0)

#define CHECK_LASVK(call)                                                                        \
    do {                                                                                         \
        LasvkStatus s_ = (call);                                                                 \
        if (s_ != LASVK_OK) {                                                                    \
            fprintf(stderr, "error: %s: %s\n", lasvk_status_name(s_), lasvk_last_error());       \
            exit(1);                                                                             \
        }                                                                                        \
    } while (0)

#define EXPECT(cond, ...)                      \
    do {                                       \
        if (!(cond)) {                         \
            fprintf(stderr, "check failed: "); \
            fprintf(stderr, __VA_ARGS__);      \
            fprintf(stderr, "\n");             \
            exit(1);                           \
        }                                      \
    } while (0)

static int32_t on_progress(void *user, const char *stage, uint32_t step, uint32_t total) {
    int *steps_seen = user;
    if (step == 0) printf("  %s (%u)\n", stage, total);
    (*steps_seen)++;
    return 0;
}

struct Host {
    VkInstance instance;
    VkDebugUtilsMessengerEXT messenger;
    VkPhysicalDevice physical;
    VkDevice device;
    uint32_t family;
    VkQueue queue;
};

static struct Host create_host(void) {
    struct Host h = {0};
    const char *layers[] = {"VK_LAYER_KHRONOS_validation"};
    const char *extensions[] = {VK_EXT_DEBUG_UTILS_EXTENSION_NAME};
    VkDebugUtilsMessengerCreateInfoEXT messenger = {
        .sType = VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT,
        .messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
        .messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                       VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT,
        .pfnUserCallback = on_message,
    };
    VkApplicationInfo app = {
        .sType = VK_STRUCTURE_TYPE_APPLICATION_INFO,
        .pApplicationName = "attach_chair",
        .apiVersion = VK_API_VERSION_1_2,
    };
    VkInstanceCreateInfo info = {
        .sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
        .pNext = &messenger,
        .pApplicationInfo = &app,
        .enabledLayerCount = 1,
        .ppEnabledLayerNames = layers,
        .enabledExtensionCount = 1,
        .ppEnabledExtensionNames = extensions,
    };
    CHECK_VK(vkCreateInstance(&info, NULL, &h.instance));
    PFN_vkCreateDebugUtilsMessengerEXT create_messenger =
        (PFN_vkCreateDebugUtilsMessengerEXT)vkGetInstanceProcAddr(h.instance, "vkCreateDebugUtilsMessengerEXT");
    EXPECT(create_messenger != NULL, "no vkCreateDebugUtilsMessengerEXT");
    CHECK_VK(create_messenger(h.instance, &messenger, NULL, &h.messenger));

    uint32_t count = 1;
    VkResult r = vkEnumeratePhysicalDevices(h.instance, &count, &h.physical);
    EXPECT((r == VK_SUCCESS || r == VK_INCOMPLETE) && count > 0, "no Vulkan device");
    uint32_t families = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(h.physical, &families, NULL);
    VkQueueFamilyProperties props[16];
    if (families > 16) families = 16;
    vkGetPhysicalDeviceQueueFamilyProperties(h.physical, &families, props);
    h.family = UINT32_MAX;
    for (uint32_t i = 0; i < families; i++) {
        if (props[i].queueFlags & VK_QUEUE_COMPUTE_BIT) {
            h.family = i;
            break;
        }
    }
    EXPECT(h.family != UINT32_MAX, "no compute queue family");
    float priority = 1.0f;
    VkDeviceQueueCreateInfo queue = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO,
        .queueFamilyIndex = h.family,
        .queueCount = 1,
        .pQueuePriorities = &priority,
    };
    VkDeviceCreateInfo device = {
        .sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO,
        .queueCreateInfoCount = 1,
        .pQueueCreateInfos = &queue,
    };
    CHECK_VK(vkCreateDevice(h.physical, &device, NULL, &h.device));
    vkGetDeviceQueue(h.device, h.family, 0, &h.queue);
    return h;
}

static void destroy_host(struct Host *h) {
    vkDestroyDevice(h->device, NULL);
    PFN_vkDestroyDebugUtilsMessengerEXT destroy_messenger =
        (PFN_vkDestroyDebugUtilsMessengerEXT)vkGetInstanceProcAddr(h->instance, "vkDestroyDebugUtilsMessengerEXT");
    destroy_messenger(h->instance, h->messenger, NULL);
    vkDestroyInstance(h->instance, NULL);
}

/* Copies `size` bytes of `src` into host memory with the host's own commands. */
static void read_back(struct Host *h, VkBuffer src, VkDeviceSize size, void *dst) {
    VkBufferCreateInfo binfo = {
        .sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO,
        .size = size,
        .usage = VK_BUFFER_USAGE_TRANSFER_DST_BIT,
    };
    VkBuffer staging;
    CHECK_VK(vkCreateBuffer(h->device, &binfo, NULL, &staging));
    VkMemoryRequirements req;
    vkGetBufferMemoryRequirements(h->device, staging, &req);
    VkPhysicalDeviceMemoryProperties mem;
    vkGetPhysicalDeviceMemoryProperties(h->physical, &mem);
    uint32_t type = UINT32_MAX;
    VkMemoryPropertyFlags want = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
    for (uint32_t i = 0; i < mem.memoryTypeCount; i++) {
        if ((req.memoryTypeBits & (1u << i)) && (mem.memoryTypes[i].propertyFlags & want) == want) {
            type = i;
            break;
        }
    }
    EXPECT(type != UINT32_MAX, "no host-visible memory type");
    VkMemoryAllocateInfo ainfo = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO,
        .allocationSize = req.size,
        .memoryTypeIndex = type,
    };
    VkDeviceMemory memory;
    CHECK_VK(vkAllocateMemory(h->device, &ainfo, NULL, &memory));
    CHECK_VK(vkBindBufferMemory(h->device, staging, memory, 0));

    VkCommandPoolCreateInfo pinfo = {.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO, .queueFamilyIndex = h->family};
    VkCommandPool pool;
    CHECK_VK(vkCreateCommandPool(h->device, &pinfo, NULL, &pool));
    VkCommandBufferAllocateInfo cinfo = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO,
        .commandPool = pool,
        .level = VK_COMMAND_BUFFER_LEVEL_PRIMARY,
        .commandBufferCount = 1,
    };
    VkCommandBuffer cmd;
    CHECK_VK(vkAllocateCommandBuffers(h->device, &cinfo, &cmd));
    VkCommandBufferBeginInfo begin = {
        .sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO,
        .flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT,
    };
    CHECK_VK(vkBeginCommandBuffer(cmd, &begin));
    VkBufferCopy region = {.size = size};
    vkCmdCopyBuffer(cmd, src, staging, 1, &region);
    VkMemoryBarrier to_host = {
        .sType = VK_STRUCTURE_TYPE_MEMORY_BARRIER,
        .srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT,
        .dstAccessMask = VK_ACCESS_HOST_READ_BIT,
    };
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &to_host, 0, NULL, 0,
                         NULL);
    CHECK_VK(vkEndCommandBuffer(cmd));
    VkSubmitInfo submit = {.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO, .commandBufferCount = 1, .pCommandBuffers = &cmd};
    CHECK_VK(vkQueueSubmit(h->queue, 1, &submit, VK_NULL_HANDLE));
    CHECK_VK(vkQueueWaitIdle(h->queue));
    void *mapped;
    CHECK_VK(vkMapMemory(h->device, memory, 0, size, 0, &mapped));
    memcpy(dst, mapped, (size_t)size);
    vkUnmapMemory(h->device, memory);
    vkDestroyCommandPool(h->device, pool, NULL);
    vkDestroyBuffer(h->device, staging, NULL);
    vkFreeMemory(h->device, memory, NULL);
}

int main(int argc, char **argv) {
    uint32_t steps = argc > 1 ? (uint32_t)atoi(argv[1]) : 50;
    uint32_t sdf_steps = argc > 2 ? (uint32_t)atoi(argv[2]) : 20;
    EXPECT(lasvk_api_version() == LASVK_API_VERSION, "library API %u, header %u", lasvk_api_version(),
           LASVK_API_VERSION);

    struct Host h = create_host();
    LasvkHostDevice host = {
        .struct_size = sizeof host,
        .instance_api_version = VK_API_VERSION_1_2,
        .get_instance_proc_addr = vkGetInstanceProcAddr,
        .instance = h.instance,
        .physical_device = h.physical,
        .device = h.device,
        .queue = h.queue,
        .queue_family_index = h.family,
    };
    LasvkContext ctx = NULL;
    CHECK_LASVK(lasvk_context_attach(&host, &ctx));
    const char *name = NULL;
    CHECK_LASVK(lasvk_context_device_name(ctx, &name));
    printf("las-vk attached to %s\n", name);

    LasvkModels models = NULL;
    CHECK_LASVK(lasvk_models_load(ctx, NULL, 0, &models)); /* the bundled model */

    LasvkGenerateOptions options = {.struct_size = sizeof options};
    CHECK_LASVK(lasvk_generate_options_init(&options));
    int steps_seen = 0;
    options.category = "chair";
    options.steps = steps;
    options.sdf_steps = sdf_steps;
    options.outputs = LASVK_OUTPUT_HOST | LASVK_OUTPUT_VULKAN_BUFFERS;
    options.progress = on_progress;
    options.progress_user = &steps_seen;
    LasvkResult result = NULL;
    CHECK_LASVK(lasvk_generate(ctx, models, &options, &result));
    EXPECT(steps_seen >= (int)(steps + sdf_steps), "progress reported %d steps", steps_seen);

    uint32_t count = 0;
    CHECK_LASVK(lasvk_result_count(result, &count));
    EXPECT(count == 1, "%u meshes", count);
    LasvkMesh mesh = {.struct_size = sizeof mesh};
    CHECK_LASVK(lasvk_result_mesh(result, 0, &mesh));
    EXPECT(mesh.vertex_count > 0 && mesh.index_count > 0 && mesh.index_count % 3 == 0, "%u vertices, %u indices",
           mesh.vertex_count, mesh.index_count);
    for (uint32_t i = 0; i < 3 * mesh.vertex_count; i++) {
        EXPECT(isfinite(mesh.positions[i]) && fabsf(mesh.positions[i]) <= 1.01f, "position %u is %g", i,
               mesh.positions[i]);
        EXPECT(isfinite(mesh.normals[i]), "normal %u is %g", i, mesh.normals[i]);
    }
    for (uint32_t i = 0; i < mesh.index_count; i++) {
        EXPECT(mesh.indices[i] < mesh.vertex_count, "index %u is %u of %u vertices", i, mesh.indices[i],
               mesh.vertex_count);
    }

    LasvkMeshBuffers buffers = {.struct_size = sizeof buffers};
    CHECK_LASVK(lasvk_result_buffers(result, 0, &buffers));
    EXPECT(buffers.vertex_count == mesh.vertex_count && buffers.index_count == mesh.index_count,
           "buffer counts differ from the host arrays");
    CHECK_VK(vkWaitForFences(h.device, 1, &buffers.ready, VK_TRUE, UINT64_MAX));
    size_t pos_bytes = (size_t)mesh.vertex_count * 3 * sizeof(float);
    size_t idx_bytes = (size_t)mesh.index_count * sizeof(uint32_t);
    float *positions = malloc(pos_bytes);
    float *normals = malloc(pos_bytes);
    uint32_t *indices = malloc(idx_bytes);
    EXPECT(positions && normals && indices, "out of memory");
    read_back(&h, buffers.positions, pos_bytes, positions);
    read_back(&h, buffers.normals, pos_bytes, normals);
    read_back(&h, buffers.indices, idx_bytes, indices);
    EXPECT(memcmp(positions, mesh.positions, pos_bytes) == 0, "positions buffer differs from the host array");
    EXPECT(memcmp(normals, mesh.normals, pos_bytes) == 0, "normals buffer differs from the host array");
    EXPECT(memcmp(indices, mesh.indices, idx_bytes) == 0, "index buffer differs from the host array");
    free(positions);
    free(normals);
    free(indices);

    LasvkStats stats = {.struct_size = sizeof stats};
    CHECK_LASVK(lasvk_context_stats(ctx, &stats));
    printf("chair: %u vertices, %u triangles from %u cells; occupancy %.0f ms, handoff %.0f ms, sdf %.0f ms, "
           "peak GPU memory %.1f MB, %u pipelines\n",
           mesh.vertex_count, mesh.index_count / 3, mesh.cells, stats.occupancy_ms, stats.handoff_ms, stats.sdf_ms,
           stats.peak_gpu_bytes / 1e6, stats.pipelines);
    EXPECT(stats.generations == 1 && stats.attached == 1, "stats: %u generations, attached %u", stats.generations,
           stats.attached);

    /* The context refuses to go while its models and results exist. */
    EXPECT(lasvk_context_destroy(ctx) == LASVK_ERROR_IN_USE, "destroying a context in use");
    CHECK_LASVK(lasvk_result_destroy(result));
    CHECK_LASVK(lasvk_models_destroy(models));
    CHECK_LASVK(lasvk_context_destroy(ctx));
    EXPECT(lasvk_context_destroy(ctx) == LASVK_ERROR_INVALID_HANDLE, "destroying a destroyed context");

    destroy_host(&h); /* the validation layer reports any object las-vk left on the device */
    if (validation_messages > 0) {
        fprintf(stderr, "%d validation messages\n", validation_messages);
        return 1;
    }
    printf("ok\n");
    return 0;
}
