// Kelvin Sculpt viewport: the mesh in a soft studio light, an optional heat map of how far each
// point moved from the loaded mesh, and an optional wireframe. Lighting is computed in linear
// RGB; the target is sRGB where the format allows (the hardware encodes), else we encode here.
//
// Software rasterisers (llvmpipe) pay per triangle for every value passed from the vertex to
// the fragment stage, and a dense mesh's triangles cover a pixel or two. So the plain shader
// passes only the normal: the material colour is a per-draw uniform, and the direction to the
// eye comes from the fragment's position in the target. The textured, matcap and masked
// entry points are separate pipelines, so the plain one pays for none of their values.

struct Uniforms {
    clip_from_world: mat4x4<f32>,
    view_from_world: mat4x4<f32>,
    // view-space direction to the pixel at framebuffer (x, y), with z = -1:
    // (x * view_ray.x + view_ray.y, y * view_ray.z + view_ray.w, -1)
    view_ray: vec4<f32>,
    // world distance shown as full heat (used by the heat-map entry points)
    heat_scale: f32,
    wire_alpha: f32,
    // added to a wireframe vertex's clip z: the depth of a point a little towards the eye
    wire_depth_offset: f32,
    _pad: f32,
};

// True when the target is not an sRGB format, so the shader encodes. A pipeline constant, not
// a uniform: llvmpipe pays for a uniform branch around the encoding even where it is skipped.
override ENCODE_SRGB: bool = false;

// Which built-in matcap fs_matcap draws (see `matcap`): a pipeline constant, as ENCODE_SRGB.
override MATCAP: u32 = 0u;

struct Surface {
    // linear RGBA base colour of the draw's material
    color: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var<uniform> surface: Surface;
// the draw's base-colour texture (textured pipelines only)
@group(1) @binding(0) var base_color_texture: texture_2d<f32>;
@group(1) @binding(1) var base_color_sampler: sampler;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
};

struct HeatOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
    @location(1) heat: f32,
};

struct TexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
    @location(1) uv: vec2<f32>,
};

// The masked variants: one more value per vertex, the mask in [0, 1] (0 = unmasked).
struct MaskOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
    @location(1) mask: f32,
};

struct HeatMaskOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
    @location(1) heat: f32,
    @location(2) mask: f32,
};

struct TexMaskOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal_view: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) mask: f32,
};

@vertex
fn vs_main(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>) -> VsOut {
    var out: VsOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    return out;
}

@vertex
fn vs_heat(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) rest: vec3<f32>,
) -> HeatOut {
    var out: HeatOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    out.heat = length(position - rest) / u.heat_scale;
    return out;
}

@vertex
fn vs_tex(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(3) uv: vec2<f32>,
) -> TexOut {
    var out: TexOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    out.uv = uv;
    return out;
}

@vertex
fn vs_mask(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(4) mask: f32,
) -> MaskOut {
    var out: MaskOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    out.mask = mask;
    return out;
}

@vertex
fn vs_heat_mask(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) rest: vec3<f32>,
    @location(4) mask: f32,
) -> HeatMaskOut {
    var out: HeatMaskOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    out.heat = length(position - rest) / u.heat_scale;
    out.mask = mask;
    return out;
}

@vertex
fn vs_tex_mask(
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(3) uv: vec2<f32>,
    @location(4) mask: f32,
) -> TexMaskOut {
    var out: TexMaskOut;
    out.clip = u.clip_from_world * vec4<f32>(position, 1.0);
    out.normal_view = (u.view_from_world * vec4<f32>(normal, 0.0)).xyz;
    out.uv = uv;
    out.mask = mask;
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
    if (!ENCODE_SRGB) {
        return linear;
    }
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let low = c * 12.92;
    let high = 1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055;
    return select(high, low, c <= vec3<f32>(0.0031308));
}

// x^48 by squaring (pow is exp2(log2) in software rasterisers)
fn pow48(x: f32) -> f32 {
    let x3 = x * x * x;
    let x6 = x3 * x3;
    let x12 = x6 * x6;
    let x24 = x12 * x12;
    return x24 * x24;
}

// The view-space direction from the fragment at `frag` to the eye.
fn to_eye_at(frag: vec4<f32>) -> vec3<f32> {
    let ray = vec3<f32>(frag.x * u.view_ray.x + u.view_ray.y, frag.y * u.view_ray.z + u.view_ray.w, -1.0);
    return normalize(-ray);
}

// The unit normal, turned towards the eye: two-sided, open meshes and folds show their inside
// lit too.
fn facing_normal(normal_view: vec3<f32>, to_eye: vec3<f32>) -> vec3<f32> {
    var n = normalize(normal_view);
    if (dot(n, to_eye) < 0.0) {
        n = -n;
    }
    return n;
}

fn shade(frag: vec4<f32>, normal_view: vec3<f32>, albedo: vec3<f32>) -> vec4<f32> {
    return vec4<f32>(encode(lit(frag, normal_view, albedo)), 1.0);
}

// The studio light on `albedo`, in linear RGB.
fn lit(frag: vec4<f32>, normal_view: vec3<f32>, albedo: vec3<f32>) -> vec3<f32> {
    let to_eye = to_eye_at(frag);
    let n = facing_normal(normal_view, to_eye);
    let key = normalize(vec3<f32>(0.45, 0.75, 0.55));
    let fill = normalize(vec3<f32>(-0.7, 0.15, 0.35));
    let diffuse = 0.75 * max(dot(n, key), 0.0) + 0.2 * max(dot(n, fill), 0.0);
    let sky = 0.5 + 0.5 * n.y;
    let half_vector = normalize(key + to_eye);
    let specular = 0.12 * pow48(max(dot(n, half_vector), 0.0));
    let edge = 1.0 - max(dot(n, to_eye), 0.0);
    let rim = 0.08 * edge * edge * edge;
    return albedo * (0.06 + 0.12 * sky + diffuse) + vec3<f32>(specular + rim);
}

// A masked point reads darker: a fifth of its light (linear) at full mask.
fn masked(linear: vec3<f32>, mask: f32) -> vec4<f32> {
    return vec4<f32>(encode(linear * (1.0 - 0.8 * clamp(mask, 0.0, 1.0))), 1.0);
}

// The built-in matcaps, computed from the view-space normal (what a matcap image stores,
// without an image): 0 clay, 1 red wax, 2 chrome, 3 soft white. Linear RGB.
fn matcap(frag: vec4<f32>, normal_view: vec3<f32>) -> vec3<f32> {
    let to_eye = to_eye_at(frag);
    let n = facing_normal(normal_view, to_eye);
    let key = normalize(vec3<f32>(-0.6, 0.55, 0.58));
    let along = dot(n, key);
    let half_vector = normalize(key + to_eye);
    let gloss = pow48(max(dot(n, half_vector), 0.0));
    let edge = 1.0 - max(dot(n, to_eye), 0.0);
    if (MATCAP == 1u) {
        // red wax: light wraps far round (subsurface), a tight wet highlight, warm rim
        let wrap = clamp((along + 0.6) / 1.6, 0.0, 1.0);
        let base = vec3<f32>(0.42, 0.035, 0.025) * (0.12 + 0.88 * wrap * wrap);
        return base + vec3<f32>(0.5, 0.12, 0.08) * edge * edge * edge + vec3<f32>(0.55 * gloss * gloss);
    }
    if (MATCAP == 2u) {
        // chrome: the eye's ray reflected into a bright sky over a dark ground, with a hard
        // horizon, and the key light as a hot spot
        let r = reflect(-to_eye, n);
        let sky = mix(vec3<f32>(0.32, 0.36, 0.42), vec3<f32>(0.9, 0.93, 0.97), smoothstep(0.0, 0.7, r.y));
        let ground = mix(vec3<f32>(0.012, 0.012, 0.014), vec3<f32>(0.16, 0.14, 0.12), smoothstep(-0.7, -0.02, r.y));
        let env = select(ground, sky, r.y > 0.0);
        let spot = pow48(max(dot(r, key), 0.0));
        return env * (1.0 - 0.5 * edge) + vec3<f32>(2.0 * spot);
    }
    let facing = 1.0 - edge;
    if (MATCAP == 3u) {
        // soft white: broad light wrapped far round and a gentle falloff to the outline, so
        // form reads without glare
        let wrap = clamp((along + 0.5) / 1.5, 0.0, 1.0);
        let base = vec3<f32>(0.8, 0.8, 0.78);
        return base * (0.12 + 0.5 * wrap + 0.3 * facing) + vec3<f32>(0.03 * gloss);
    }
    // clay: warm and matte, lit from the upper left, darker towards the outline, a faint
    // sheen
    let base = vec3<f32>(0.58, 0.43, 0.33);
    let lit_clay = base * (0.05 + 0.7 * max(along, 0.0) + 0.25 * facing);
    return lit_clay + vec3<f32>(0.05 * gloss) + vec3<f32>(0.03, 0.02, 0.015) * max(-n.y, 0.0);
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return shade(in.clip, in.normal_view, surface.color.rgb);
}

// The heat map fades in from the material over the first 8% of the scale, so the edge of the
// moved region reads as a falloff, not a seam.
@fragment
fn fs_heat(in: HeatOut) -> @location(0) vec4<f32> {
    let albedo = mix(surface.color.rgb, heat_ramp(in.heat), smoothstep(0.0, 0.08, in.heat));
    return shade(in.clip, in.normal_view, albedo);
}

@fragment
fn fs_tex(in: TexOut) -> @location(0) vec4<f32> {
    let texel = textureSample(base_color_texture, base_color_sampler, in.uv);
    return shade(in.clip, in.normal_view, surface.color.rgb * texel.rgb);
}

@fragment
fn fs_matcap(in: VsOut) -> @location(0) vec4<f32> {
    return vec4<f32>(encode(matcap(in.clip, in.normal_view)), 1.0);
}

@fragment
fn fs_mask(in: MaskOut) -> @location(0) vec4<f32> {
    return masked(lit(in.clip, in.normal_view, surface.color.rgb), in.mask);
}

@fragment
fn fs_heat_mask(in: HeatMaskOut) -> @location(0) vec4<f32> {
    let albedo = mix(surface.color.rgb, heat_ramp(in.heat), smoothstep(0.0, 0.08, in.heat));
    return masked(lit(in.clip, in.normal_view, albedo), in.mask);
}

@fragment
fn fs_tex_mask(in: TexMaskOut) -> @location(0) vec4<f32> {
    let texel = textureSample(base_color_texture, base_color_sampler, in.uv);
    return masked(lit(in.clip, in.normal_view, surface.color.rgb * texel.rgb), in.mask);
}

@fragment
fn fs_matcap_mask(in: MaskOut) -> @location(0) vec4<f32> {
    return masked(matcap(in.clip, in.normal_view), in.mask);
}

// The wireframe: the mesh's edges as lines, drawn as if a little nearer the eye (a fixed
// fraction of their distance) so they win the depth test against their own triangles but not
// against a surface in front of them.
@vertex
fn vs_wire(@location(0) position: vec3<f32>) -> @builtin(position) vec4<f32> {
    var clip = u.clip_from_world * vec4<f32>(position, 1.0);
    clip.z = clip.z + u.wire_depth_offset;
    return clip;
}

@fragment
fn fs_wire() -> @location(0) vec4<f32> {
    // near-black, in the target's encoding
    return vec4<f32>(encode(vec3<f32>(0.0031, 0.0031, 0.0039)), u.wire_alpha);
}
