/*
 * Sketch-conditioned generation from C: a sketch drawn into memory (gray pixels), one ViT
 * handle loaded once and used by two generate calls (keep-all, DDIM), a log callback.
 *
 *   cc -I include examples/c/sketch_memory.c -L target/release -llas_vk
 *   ./a.out OCCUPANCY.safetensors SDF.safetensors VIT.safetensors [steps] [sdf_steps]
 *
 * With --unlink-vit last, the ViT file is deleted right after lasvk_vit_load: the two
 * generations succeed without it, so they never read it again. Exit status 0 only if
 * everything checks out.
 */
#include <las_vk.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define CHECK(call)                                                                              \
    do {                                                                                         \
        LasvkStatus s_ = (call);                                                                 \
        if (s_ != LASVK_OK) {                                                                    \
            fprintf(stderr, "error: %s: %s\n", lasvk_status_name(s_), lasvk_last_error());       \
            exit(1);                                                                             \
        }                                                                                        \
    } while (0)

#define SIDE 224

static void on_log(void *user, uint32_t level, const char *message) {
    int *lines = user;
    (*lines)++;
    printf("%s: %s\n", level == LASVK_LOG_WARNING ? "warning" : "info", message);
}

/* White with a black box and a diagonal, rows padded to `stride` bytes. */
static unsigned char *draw_sketch(uint32_t stride) {
    unsigned char *px = malloc((size_t)stride * SIDE);
    if (!px) {
        exit(1);
    }
    memset(px, 255, (size_t)stride * SIDE);
    for (int i = 40; i < 184; i++) {
        px[40 * stride + i] = px[183 * stride + i] = 0;
        px[i * stride + 40] = px[i * stride + 183] = 0;
        px[i * stride + i] = 0;
    }
    return px;
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s OCCUPANCY SDF VIT [steps] [sdf_steps] [--unlink-vit]\n", argv[0]);
        return 2;
    }
    int unlink_vit = strcmp(argv[argc - 1], "--unlink-vit") == 0;
    int numbers = argc - unlink_vit;
    uint32_t steps = numbers > 4 ? (uint32_t)atoi(argv[4]) : 50;
    uint32_t sdf_steps = numbers > 5 ? (uint32_t)atoi(argv[5]) : 20;
    printf("las-vk %s, C API %u\n", lasvk_version(), lasvk_api_version());
    if (lasvk_api_version() != LASVK_API_VERSION) {
        fprintf(stderr, "library API %u, header %u\n", lasvk_api_version(), LASVK_API_VERSION);
        return 1;
    }

    LasvkContextOptions context_options = {sizeof(LasvkContextOptions), 1, NULL, NULL};
    LasvkContext ctx = NULL;
    CHECK(lasvk_context_create(&context_options, &ctx));
    int log_lines = 0;
    CHECK(lasvk_context_set_log(ctx, on_log, &log_lines));

    LasvkModelSource sources[2] = {{sizeof(LasvkModelSource), 0, argv[1], NULL, 0, NULL},
                                   {sizeof(LasvkModelSource), 0, argv[2], NULL, 0, NULL}};
    LasvkModels models = NULL;
    CHECK(lasvk_models_load(ctx, sources, 2, &models));
    LasvkModelSource vit_source = {sizeof(LasvkModelSource), 0, argv[3], NULL, 0, NULL};
    LasvkVit vit = NULL;
    CHECK(lasvk_vit_load(ctx, &vit_source, 0, &vit));
    if (unlink_vit && remove(argv[3]) != 0) {
        fprintf(stderr, "could not delete %s\n", argv[3]);
        return 1;
    }

    uint32_t stride = SIDE + 8;
    unsigned char *pixels = draw_sketch(stride);
    LasvkSketchImage sketch = {sizeof(LasvkSketchImage), LASVK_PIXELS_GRAY8, SIDE, SIDE, stride, 0, pixels};

    LasvkGenerateOptions o;
    memset(&o, 0, sizeof o);
    o.struct_size = sizeof o;
    CHECK(lasvk_generate_options_init(&o));
    o.sketch_image = &sketch;
    o.view = "side-left";
    o.vit = vit;
    o.steps = steps;
    o.sdf_steps = sdf_steps;
    o.flags = LASVK_GENERATE_KEEP_ALL | LASVK_GENERATE_DDIM;

    uint32_t meshes_seen = 0;
    for (int call = 0; call < 2; call++) {
        o.seed = (uint64_t)call;
        LasvkResult result = NULL;
        CHECK(lasvk_generate(ctx, models, &o, &result));
        uint32_t count = 0;
        CHECK(lasvk_result_count(result, &count));
        for (uint32_t i = 0; i < count; i++) {
            LasvkMesh mesh;
            memset(&mesh, 0, sizeof mesh);
            mesh.struct_size = sizeof mesh;
            CHECK(lasvk_result_mesh(result, i, &mesh));
            for (uint32_t k = 0; k < mesh.index_count; k++) {
                if (mesh.indices[k] >= mesh.vertex_count) {
                    fprintf(stderr, "index %u out of range\n", mesh.indices[k]);
                    return 1;
                }
            }
            printf("generation %d, mesh %u: %u vertices, %u triangles\n", call, i, mesh.vertex_count,
                   mesh.index_count / 3);
            meshes_seen++;
        }
        CHECK(lasvk_result_destroy(result));
    }
    free(pixels);
    CHECK(lasvk_vit_destroy(vit));
    CHECK(lasvk_models_destroy(models));
    CHECK(lasvk_context_set_log(ctx, NULL, NULL));
    CHECK(lasvk_context_destroy(ctx));
    if (meshes_seen != 2 || log_lines == 0) {
        fprintf(stderr, "expected 2 meshes and some log lines, got %u and %d\n", meshes_seen, log_lines);
        return 1;
    }
    printf("ok\n");
    return 0;
}
