// Copies the offscreen viewport image into egui's render pass: a rectangle (two triangles)
// covering the callback's viewport, sampled texel for texel with a nearest sampler. Under
// llvmpipe this measured about 1 ms faster than one oversized triangle reading each texel
// with textureLoad at a computed coordinate (bench --render).

@group(0) @binding(0) var image: texture_2d<f32>;
@group(0) @binding(1) var nearest: sampler;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_blit(@builtin(vertex_index) i: u32) -> VsOut {
    // corners 0 1 2, 2 1 3 of the rectangle (-1,-1) .. (1,1)
    let corner = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(-1.0, 1.0),
        vec2<f32>(-1.0, 1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
    );
    let p = corner[i];
    var out: VsOut;
    out.clip = vec4<f32>(p, 0.0, 1.0);
    out.uv = vec2<f32>(0.5 * p.x + 0.5, 0.5 - 0.5 * p.y);
    return out;
}

@fragment
fn fs_blit(in: VsOut) -> @location(0) vec4<f32> {
    return textureSample(image, nearest, in.uv);
}

// The texel under the fragment, for a source as large as the whole target (the retained side
// panel): the viewport only limits where it is copied.
@fragment
fn fs_at_position(in: VsOut) -> @location(0) vec4<f32> {
    return textureLoad(image, vec2<u32>(in.clip.xy), 0);
}
