#version 450
// Shades the rasterised ids: per output pixel, SS x SS samples; each covered sample gets the
// perspective-correct interpolated vertex normal (turned toward the eye), lit by a key and a
// fill light with ambient; samples are averaged and packed as RGBA8 (R in the low byte).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "raster_common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint WIDTH = 1;  // output pixels
layout(constant_id = 2) const uint HEIGHT = 1;
layout(constant_id = 3) const uint SS = 1;  // samples per output pixel and axis
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Camera { float data[]; } camera;
layout(set = 0, binding = 1) readonly buffer Positions { float data[]; } positions;
layout(set = 0, binding = 2) readonly buffer Normals { float data[]; } normals;
layout(set = 0, binding = 3) readonly buffer Indices { uint data[]; } indices;
layout(set = 0, binding = 4) readonly buffer Ids { uint data[]; } ids;  // (WIDTH * SS) x (HEIGHT * SS)
layout(set = 0, binding = 5) writeonly buffer Image { uint data[]; } image;  // WIDTH x HEIGHT RGBA8

vec3 camera_vec(uint at) { return vec3(camera.data[at], camera.data[at + 1u], camera.data[at + 2u]); }
vec3 position(uint v) { return vec3(positions.data[3u * v], positions.data[3u * v + 1u], positions.data[3u * v + 2u]); }
vec3 normal(uint v) { return vec3(normals.data[3u * v], normals.data[3u * v + 1u], normals.data[3u * v + 2u]); }

vec3 shade_sample(uint t, vec2 p) {
    const uint v0 = indices.data[3u * t], v1 = indices.data[3u * t + 1u], v2 = indices.data[3u * t + 2u];
    const vec3 q0 = position(v0), q1 = position(v1), q2 = position(v2);
    const mat4 m = CAMERA_MATRIX(camera.data);
    const uint sw = WIDTH * SS, sh = HEIGHT * SS;
    const vec4 c0 = m * vec4(q0, 1.0), c1 = m * vec4(q1, 1.0), c2 = m * vec4(q2, 1.0);
    const vec3 s0 = project(m, vec4(q0, 1.0), sw, sh);
    const vec3 s1 = project(m, vec4(q1, 1.0), sw, sh);
    const vec3 s2 = project(m, vec4(q2, 1.0), sw, sh);
    const float area = edge(s0.xy, s1.xy, s2.xy);
    // Screen-space barycentrics, made perspective-correct with 1 / w.
    vec3 b = vec3(edge(s1.xy, s2.xy, p), edge(s2.xy, s0.xy, p), edge(s0.xy, s1.xy, p)) / area;
    b = max(b, vec3(0.0)) / vec3(c0.w, c1.w, c2.w);
    b /= max(b.x + b.y + b.z, 1e-30);
    const vec3 world = b.x * q0 + b.y * q1 + b.z * q2;
    vec3 n = b.x * normal(v0) + b.y * normal(v1) + b.z * normal(v2);
    if (!(dot(n, n) > 1e-20)) {
        n = cross(q1 - q0, q2 - q0);
    }
    n = normalize(n);
    const vec3 to_eye = normalize(camera_vec(CAMERA_EYE) - world);
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    const vec3 key = camera_vec(CAMERA_KEY_LIGHT), fill = camera_vec(CAMERA_FILL_LIGHT);
    const float diffuse = 0.75 * max(dot(n, key), 0.0) + 0.25 * max(dot(n, fill), 0.0);
    const vec3 h = normalize(key + to_eye);
    const float specular = 0.15 * pow(max(dot(n, h), 0.0), 32.0);
    return camera_vec(CAMERA_BASE_COLOUR) * (0.22 + diffuse) + vec3(specular);
}

void main() {
    GRID_STRIDE_LOOP(pixel, WIDTH * HEIGHT, WG) {
        const uint px = pixel % WIDTH, py = pixel / WIDTH;
        vec3 sum = vec3(0.0);
        for (uint sy = 0u; sy < SS; ++sy) {
            for (uint sx = 0u; sx < SS; ++sx) {
                const uint x = px * SS + sx, y = py * SS + sy;
                const uint t = ids.data[y * WIDTH * SS + x];
                sum += t == 0xffffffffu ? camera_vec(CAMERA_BACKGROUND) : shade_sample(t, vec2(x + 0.5, y + 0.5));
            }
        }
        const uvec3 rgb = uvec3(clamp(sum / float(SS * SS), 0.0, 1.0) * 255.0 + 0.5);
        image.data[pixel] = rgb.r | (rgb.g << 8) | (rgb.b << 16) | (255u << 24);
    }
}
