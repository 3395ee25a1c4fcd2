// Kelvin Sculpt viewport: smooth shading from vertex normals in a soft studio light.

struct Uniforms {
    clip_from_world: mat4x4<f32>,
    view_from_world: mat4x4<f32>,
    base_color: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
    @location(1) position_view: vec3<f32>,
};

@vertex
fn vs_main(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>) -> VsOut {
    var out: VsOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    out.position_view = (u.view_from_world * vec4<f32>(position, 1.0)).xyz;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let to_eye = normalize(-in.position_view);
    var n = normalize(in.normal_view);
    if (dot(n, to_eye) < 0.0) {
        n = -n; // two-sided: open meshes show their inside lit too
    }
    let key = normalize(vec3<f32>(0.45, 0.75, 0.55));
    let fill = normalize(vec3<f32>(-0.7, 0.15, 0.35));
    let diffuse = 0.72 * max(dot(n, key), 0.0) + 0.22 * max(dot(n, fill), 0.0);
    let sky = 0.5 + 0.5 * n.y;
    let half_vector = normalize(key + to_eye);
    let specular = 0.22 * pow(max(dot(n, half_vector), 0.0), 48.0);
    let rim = 0.18 * pow(1.0 - max(dot(n, to_eye), 0.0), 3.0);
    let color = u.base_color.rgb * (0.16 + 0.24 * sky + diffuse) + vec3<f32>(specular + rim);
    return vec4<f32>(color, 1.0);
}
