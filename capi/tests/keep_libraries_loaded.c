/* Linked into the C example only for its leak check (capi/tests/c_example.rs).
 *
 * Some Vulkan drivers keep heap blocks reachable only from their own globals; lavapipe
 * (libvulkan_lvp.so, Mesa on Debian 12) does. When the Vulkan loader dlcloses the driver at
 * vkDestroyInstance, those globals are unmapped, and LeakSanitizer, which scans at exit, reports
 * the blocks as direct leaks "in <unknown module>": a leak of the driver's own bookkeeping,
 * not of las-vk, and not something las-vk can free. The executable's dlclose takes precedence
 * over libc's for every library, so this one keeps each library mapped until the process
 * exits and LeakSanitizer still sees what its globals point to. Memory that las-vk loses is
 * referenced from nowhere and is still reported. */
#include <dlfcn.h>

int dlclose(void *handle) {
    (void)handle;
    return 0;
}
