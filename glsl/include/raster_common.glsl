// Shared by the rasteriser and the shader: the camera block layout and the projection.
#ifndef LASVK_RASTER_COMMON_GLSL
#define LASVK_RASTER_COMMON_GLSL

// Camera block (f32): [0, 16) the view-projection matrix, row-major, giving Vulkan clip
// coordinates (depth in [0, 1]); then the eye position, the key and fill light directions
// (unit, toward the light), the base colour and the background colour (linear 0..1).
const uint CAMERA_EYE = 16u;
const uint CAMERA_KEY_LIGHT = 19u;
const uint CAMERA_FILL_LIGHT = 22u;
const uint CAMERA_BASE_COLOUR = 25u;
const uint CAMERA_BACKGROUND = 28u;

// The matrix from a camera block's float array (GLSL matrices are column-major: column j holds
// the row-major entries (., j)).
#define CAMERA_MATRIX(c) \
    mat4(c[0], c[4], c[8], c[12], c[1], c[5], c[9], c[13], c[2], c[6], c[10], c[14], c[3], c[7], c[11], c[15])

// Pixel coordinates (x right, y down, pixel centres at +0.5) and NDC depth; z = -1 behind the eye.
vec3 project(mat4 m, vec4 p, uint width, uint height) {
    const vec4 c = m * p;
    if (!(c.w > 1e-6)) {
        return vec3(0.0, 0.0, -1.0);
    }
    const vec3 ndc = c.xyz / c.w;
    return vec3((ndc.x * 0.5 + 0.5) * float(width), (0.5 - ndc.y * 0.5) * float(height), ndc.z);
}

// Twice the signed area of (a, b, p).
float edge(vec2 a, vec2 b, vec2 p) { return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x); }

#endif
