// Kelvin Sculpt viewport: the mesh in a soft studio light, an optional heat map of how far each
// point moved from the loaded mesh, and an optional wireframe. Lighting is computed in linear
// RGB and encoded to sRGB here when the target does not do it.

struct Uniforms {
    clip_from_world: mat4x4<f32>,
    view_from_world: mat4x4<f32>,
    // world distance shown as full heat; 0 turns the heat map off
    heat_scale: f32,
    // 1 when the target is not an sRGB format, so the shader encodes
    encode_srgb: f32,
    wire_alpha: f32,
    _pad: f32,
};

const MAX_SURFACES: u32 = 256u;

@group(0) @binding(0) var<uniform> u: Uniforms;
// linear RGBA base colour of each material; instance_index picks one per draw
@group(0) @binding(1) var<uniform> surfaces: array<vec4<f32>, MAX_SURFACES>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
    @location(1) position_view: vec3<f32>,
    @location(2) base_color: vec3<f32>,
    @location(3) heat: f32,
};

@vertex
fn vs_main(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) rest: vec3<f32>,
    @builtin(instance_index) surface: u32,
) -> VsOut {
    var out: VsOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    out.position_view = (u.view_from_world * vec4<f32>(position, 1.0)).xyz;
    out.base_color = surfaces[surface % MAX_SURFACES].rgb;
    if (u.heat_scale > 0.0) {
        out.heat = length(position - rest) / u.heat_scale;
    } else {
        out.heat = -1.0;
    }
    return out;
}

// Dark blue through cyan, green and yellow to red, for t in [0, 1].
fn heat_ramp(t: f32) -> vec3<f32> {
    let stops = array<vec3<f32>, 5>(
        vec3<f32>(0.02, 0.05, 0.45),
        vec3<f32>(0.0, 0.45, 0.8),
        vec3<f32>(0.1, 0.7, 0.2),
        vec3<f32>(0.95, 0.8, 0.05),
        vec3<f32>(0.85, 0.08, 0.03),
    );
    let x = clamp(t, 0.0, 1.0) * 4.0;
    let i = min(u32(x), 3u);
    return mix(stops[i], stops[i + 1u], x - f32(i));
}

fn encode(linear: vec3<f32>) -> vec3<f32> {
    if (u.encode_srgb < 0.5) {
        return linear;
    }
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(high, low, c <= vec3<f32>(0.0031308));
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let to_eye = normalize(-in.position_view);
    var n = normalize(in.normal_view);
    if (dot(n, to_eye) < 0.0) {
        n = -n; // two-sided: open meshes show their inside lit too
    }
    var albedo = in.base_color;
    // the heat map fades in from the material over the first 8% of the scale, so the edge of
    // the moved region reads as a falloff, not a seam
    if (in.heat >= 0.0) {
        albedo = mix(albedo, heat_ramp(in.heat), smoothstep(0.0, 0.08, in.heat));
    }
    let key = normalize(vec3<f32>(0.45, 0.75, 0.55));
    let fill = normalize(vec3<f32>(-0.7, 0.15, 0.35));
    let diffuse = 0.75 * max(dot(n, key), 0.0) + 0.2 * max(dot(n, fill), 0.0);
    let sky = 0.5 + 0.5 * n.y;
    let half_vector = normalize(key + to_eye);
    let specular = 0.12 * pow(max(dot(n, half_vector), 0.0), 48.0);
    let rim = 0.08 * pow(1.0 - max(dot(n, to_eye), 0.0), 3.0);
    let linear = albedo * (0.06 + 0.12 * sky + diffuse) + vec3<f32>(specular + rim);
    return vec4<f32>(encode(linear), 1.0);
}

// The wireframe: the mesh's edges as lines, pulled a little towards the eye so they win the
// depth test against their own triangles.
@vertex
fn vs_wire(@location(0) position: vec3<f32>) -> @builtin(position) vec4<f32> {
    var clip = u.clip_from_world * vec4<f32>(position, 1.0);
    clip.z = clip.z - 2e-4 * clip.w;
    return clip;
}

@fragment
fn fs_wire() -> @location(0) vec4<f32> {
    return vec4<f32>(0.04, 0.04, 0.05, u.wire_alpha);
}
