//! What the viewport draws on a surface besides its colour: the base-colour texture (glTF
//! `baseColorTexture` with its texture coordinate set, sampler and `KHR_texture_transform`;
//! OBJ `map_Kd`), decoded to RGBA8, and the texture coordinates of the world mesh.
//!
//! No GPU here: the renderer uploads [`Appearance::images`] and [`WorldUvs`] as they are. A
//! texture that is missing or cannot be decoded never fails a load: its surface keeps its
//! colour factor and [`Appearance::warnings`] names the file and the problem.
//!
//! Texture coordinates are per triangle corner ([`Appearance::corners`], already transformed,
//! in glTF's orientation: v grows downwards, the image's first row at v = 0). The GPU needs
//! one per vertex, so [`world_uvs`] gives a world vertex whose corners disagree (an OBJ's UV
//! seam, or a transform that differs between two materials) extra copies, appended after the
//! world vertices; the brush still moves one vertex, and the renderer writes its copies too.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

/// The largest side of an image as uploaded (wgpu's default limit); larger images are scaled
/// down on load.
pub const MAX_SIDE: u32 = 8192;

/// How a texture coordinate outside [0, 1] reads the image, along one axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Wrap {
    /// Tiles (glTF's default, 10497).
    #[default]
    Repeat,
    /// Repeats the edge texel (33071).
    Clamp,
    /// Tiles, every other tile mirrored (33648).
    Mirror,
}

impl Wrap {
    /// The glTF sampler's `wrapS`/`wrapT` code; an unknown code repeats, as the default does.
    pub fn from_gltf(code: Option<u64>) -> Self {
        match code {
            Some(33071) => Wrap::Clamp,
            Some(33648) => Wrap::Mirror,
            _ => Wrap::Repeat,
        }
    }
}

/// Texel filtering.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Filter {
    /// The nearest texel.
    Nearest,
    /// Bilinear (the default where the file says nothing).
    #[default]
    Linear,
}

impl Filter {
    /// A glTF `magFilter` or `minFilter` code: 9728 nearest, 9729 linear; the mipmap codes
    /// by their filtering within a level (9984 and 9986 nearest, 9985 and 9987 linear).
    pub fn from_gltf(code: Option<u64>) -> Self {
        match code {
            Some(9728 | 9984 | 9986) => Filter::Nearest,
            _ => Filter::Linear,
        }
    }
}

/// How a surface samples its image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sampler {
    /// Along u.
    pub wrap_u: Wrap,
    /// Along v.
    pub wrap_v: Wrap,
    /// Magnification.
    pub mag: Filter,
    /// Minification.
    pub min: Filter,
    /// Between mipmap levels; `None` reads the full-size image only (glTF `minFilter` 9728
    /// or 9729).
    pub mipmap: Option<Filter>,
}

impl Default for Sampler {
    /// What a file that says nothing gets: bilinear, mipmapped, repeating.
    fn default() -> Self {
        Self {
            wrap_u: Wrap::Repeat,
            wrap_v: Wrap::Repeat,
            mag: Filter::Linear,
            min: Filter::Linear,
            mipmap: Some(Filter::Linear),
        }
    }
}

/// The mipmap filtering a glTF `minFilter` asks for: none for 9728 and 9729 (NEAREST,
/// LINEAR), nearest level for 9984 and 9985, blended levels for 9986, 9987 and where the
/// file says nothing.
pub fn mipmap_from_gltf(code: Option<u64>) -> Option<Filter> {
    match code {
        Some(9728 | 9729) => None,
        Some(9984 | 9985) => Some(Filter::Nearest),
        _ => Some(Filter::Linear),
    }
}

/// `KHR_texture_transform`: uv' = T(offset) · R(rotation) · S(scale) · uv.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UvTransform {
    /// Added last.
    pub offset: [f32; 2],
    /// Radians, counter-clockwise in UV space as the extension defines it.
    pub rotation: f32,
    /// Applied first.
    pub scale: [f32; 2],
}

impl Default for UvTransform {
    fn default() -> Self {
        Self {
            offset: [0.0; 2],
            rotation: 0.0,
            scale: [1.0; 2],
        }
    }
}

impl UvTransform {
    /// The transformed coordinate (the extension's matrix, written out).
    pub fn apply(&self, [u, v]: [f32; 2]) -> [f32; 2] {
        let (s, c) = self.rotation.sin_cos();
        let (su, sv) = (self.scale[0] * u, self.scale[1] * v);
        [
            c * su + s * sv + self.offset[0],
            -s * su + c * sv + self.offset[1],
        ]
    }
}

/// A decoded image: sRGB-encoded RGBA8, rows top first.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Where it came from, for messages ("spot_texture.png", "image 2 of truck.glb").
    pub name: String,
    /// Width and height in texels.
    pub size: [u32; 2],
    /// `size[0] * size[1] * 4` bytes.
    pub rgba: Vec<u8>,
    /// The smaller mipmap levels, each half the last (rounded down, at least 1) down to 1×1,
    /// averaged in linear light (see [`halve`]).
    pub mips: Vec<Vec<u8>>,
}

impl Image {
    /// The size of mipmap `level` (0 = the image).
    pub fn level_size(&self, level: usize) -> [u32; 2] {
        self.size.map(|s| (s >> level.min(31)).max(1))
    }
}

/// sRGB-encoded byte → linear.
fn to_linear(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear → sRGB-encoded byte.
fn to_srgb(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let e = if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (e * 255.0).round() as u8
}

/// The next mipmap level of a `size` RGBA8 image: each texel the mean of (up to) four, colour
/// averaged in linear light (as the GPU filters an sRGB texture), alpha as it is.
pub fn halve(rgba: &[u8], size: [u32; 2]) -> ([u32; 2], Vec<u8>) {
    let [w, h] = size.map(|s| s as usize);
    let (w2, h2) = ((w / 2).max(1), (h / 2).max(1));
    let lut: Vec<f32> = (0..=255u8).map(to_linear).collect();
    let mut out = Vec::with_capacity(w2 * h2 * 4);
    for y in 0..h2 {
        for x in 0..w2 {
            let mut sum = [0.0f32; 4];
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let sx = (2 * x + dx).min(w - 1);
                let sy = (2 * y + dy).min(h - 1);
                let texel = &rgba[(sy * w + sx) * 4..][..4];
                for c in 0..3 {
                    sum[c] += lut[texel[c] as usize];
                }
                sum[3] += f32::from(texel[3]);
            }
            out.extend_from_slice(&[
                to_srgb(sum[0] / 4.0),
                to_srgb(sum[1] / 4.0),
                to_srgb(sum[2] / 4.0),
                (sum[3] / 4.0).round() as u8,
            ]);
        }
    }
    ([w2 as u32, h2 as u32], out)
}

/// Every level below `rgba` (of `size`), down to 1×1.
fn mip_chain(rgba: &[u8], size: [u32; 2]) -> Vec<Vec<u8>> {
    let mut levels: Vec<Vec<u8>> = Vec::new();
    let mut size = size;
    while size[0] > 1 || size[1] > 1 {
        let (next, level) = halve(levels.last().map_or(rgba, Vec::as_slice), size);
        levels.push(level);
        size = next;
    }
    levels
}

/// The base-colour texture of one surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceTexture {
    /// Index into [`Appearance::images`].
    pub image: usize,
    /// Which TEXCOORD_n the corners were read from (glTF `texCoord`, or the transform's own
    /// override; 0 for OBJ).
    pub texcoord: u32,
    /// Applied to the corners already; kept for `info` and tests.
    pub transform: UvTransform,
    /// Wrap and filter modes.
    pub sampler: Sampler,
}

/// The document's textures, as the viewport needs them (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct Appearance {
    /// Decoded images, each once however many surfaces use it.
    pub images: Vec<Arc<Image>>,
    /// Per surface (index as in [`super::Geometry::surfaces`]): its texture, if it has one
    /// that could be loaded.
    pub surfaces: Vec<Option<SurfaceTexture>>,
    /// Per world triangle: its corners' texture coordinates when its surface is textured;
    /// empty when no surface is (28 bytes a triangle: 560 MB of `None` on an untextured
    /// 10M-vertex mesh otherwise).
    pub corners: Vec<Option<[[f32; 2]; 3]>>,
    /// Textures that could not be shown, and why (each names its file).
    pub warnings: Vec<String>,
}

impl Appearance {
    /// Whether any surface draws a texture.
    pub fn is_textured(&self) -> bool {
        self.surfaces.iter().any(Option::is_some) && self.corners.iter().any(Option::is_some)
    }

    /// The texture of `surface`, if it draws one.
    pub fn texture_of(&self, surface: usize) -> Option<&SurfaceTexture> {
        self.surfaces.get(surface).and_then(Option::as_ref)
    }
}

/// Decodes PNG or JPEG bytes (by their content, whatever the name says) to RGBA8, scaled
/// down to at most [`MAX_SIDE`] texels a side; the error says why, for a warning.
pub fn decode(name: &str, bytes: &[u8]) -> Result<Image, String> {
    let format = image::guess_format(bytes).map_err(|_| {
        format!("{name}: not a PNG or JPEG image (unrecognised content); drawn without it")
    })?;
    if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
        return Err(format!(
            "{name}: {format:?} images are not shown (only PNG and JPEG); drawn without it"
        ));
    }
    let decoded = image::load_from_memory_with_format(bytes, format)
        .map_err(|e| format!("{name}: cannot decode the image ({e}); drawn without it"))?;
    let decoded = if decoded.width() > MAX_SIDE || decoded.height() > MAX_SIDE {
        decoded.resize(MAX_SIDE, MAX_SIDE, image::imageops::FilterType::Triangle)
    } else {
        decoded
    };
    let rgba = decoded.into_rgba8();
    if rgba.width() == 0 || rgba.height() == 0 {
        return Err(format!("{name}: the image is empty; drawn without it"));
    }
    let size = [rgba.width(), rgba.height()];
    let rgba = rgba.into_raw();
    Ok(Image {
        name: name.to_owned(),
        size,
        mips: mip_chain(&rgba, size),
        rgba,
    })
}

/// Reads and decodes the image file at `path`, named `name` in messages.
pub fn decode_file(name: &str, path: &Path) -> Result<Image, String> {
    let bytes = super::read::read_file(path).map_err(|e| {
        format!(
            "{name}: cannot read {} ({e}); drawn without it",
            path.display()
        )
    })?;
    decode(name, &bytes)
}

/// Images by a key (a file path or an image index), each decoded once.
#[derive(Default)]
pub struct ImageCache<K> {
    index: HashMap<K, Option<usize>>,
}

impl<K: std::hash::Hash + Eq> ImageCache<K> {
    /// The image of `key` in `appearance`, decoded by `load` the first time; a failure is
    /// warned about once and remembered.
    pub fn get(
        &mut self,
        appearance: &mut Appearance,
        key: K,
        load: impl FnOnce() -> Result<Image, String>,
    ) -> Option<usize> {
        *self.index.entry(key).or_insert_with(|| match load() {
            Ok(image) => {
                appearance.images.push(Arc::new(image));
                Some(appearance.images.len() - 1)
            }
            Err(why) => {
                appearance.warnings.push(why);
                None
            }
        })
    }
}

/// The world mesh's texture coordinates, one per GPU vertex (see the module docs).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WorldUvs {
    /// Per GPU vertex: the world vertices, then the copies.
    pub uvs: Vec<[f32; 2]>,
    /// The world vertex of each copy, ascending: GPU vertex `num_world + k` is a copy of
    /// world vertex `copies[k]`, so the copies of a run of world vertices are a run too.
    pub copies: Vec<u32>,
    /// World triangles (as their vertices) with a corner on a copy, and that corner's GPU
    /// vertex: `(world, gpu)` per corner.
    pub remapped: Vec<[(u32, u32); 3]>,
}

impl WorldUvs {
    /// Number of world vertices (the copies follow them).
    pub fn num_world(&self) -> usize {
        self.uvs.len() - self.copies.len()
    }

    /// The copies of world vertices `first..end`: a range of `copies`.
    pub fn copies_of(&self, first: u32, end: u32) -> std::ops::Range<usize> {
        self.copies.partition_point(|&v| v < first)..self.copies.partition_point(|&v| v < end)
    }
}

/// A world vertex and the bits of one of its coordinates.
type CopyKey = (u32, [u32; 2]);

/// Per-vertex coordinates for `num_world` world vertices from per-triangle `corners` (see
/// [`WorldUvs`]): a vertex takes its first corner's coordinate; a corner that differs (to
/// the bit) gets a copy, shared by every corner of that vertex with the same coordinate.
/// Vertices of untextured triangles only keep (0, 0).
pub fn world_uvs(
    num_world: usize,
    world_triangles: &[[u32; 3]],
    corners: &[Option<[[f32; 2]; 3]>],
) -> WorldUvs {
    let bits = |uv: [f32; 2]| uv.map(f32::to_bits);
    let mut first: Vec<Option<[f32; 2]>> = vec![None; num_world];
    let mut extra: HashMap<CopyKey, [f32; 2]> = HashMap::new();
    let pairs = || {
        world_triangles
            .iter()
            .zip(corners)
            .filter_map(|(t, c)| c.map(|c| (t, c)))
    };
    for (tri, uv) in pairs() {
        for (&v, &uv) in tri.iter().zip(&uv) {
            let Some(slot) = first.get_mut(v as usize) else {
                continue;
            };
            match slot {
                None => *slot = Some(uv),
                Some(have) if bits(*have) != bits(uv) => {
                    extra.insert((v, bits(uv)), uv);
                }
                Some(_) => {}
            }
        }
    }
    let mut keys: Vec<(CopyKey, [f32; 2])> = extra.into_iter().collect();
    keys.sort_unstable_by_key(|&(k, _)| k);
    let mut uvs: Vec<[f32; 2]> = first.iter().map(|u| u.unwrap_or([0.0; 2])).collect();
    let mut copies = Vec::with_capacity(keys.len());
    let mut copy_of: HashMap<CopyKey, u32> = HashMap::with_capacity(keys.len());
    for (key, uv) in keys {
        copy_of.insert(key, (num_world + copies.len()) as u32);
        copies.push(key.0);
        uvs.push(uv);
    }
    let mut remapped = Vec::new();
    if !copy_of.is_empty() {
        for (tri, uv) in pairs() {
            let gpu: [(u32, u32); 3] = std::array::from_fn(|k| {
                let v = tri[k];
                (v, copy_of.get(&(v, bits(uv[k]))).copied().unwrap_or(v))
            });
            if gpu.iter().any(|&(w, g)| w != g) {
                remapped.push(gpu);
            }
        }
    }
    WorldUvs {
        uvs,
        copies,
        remapped,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn the_transform_offsets_rotates_and_scales_as_the_extension_says() {
        // the extension's example: a quarter turn, then offset; (1, 0) scaled by 2 is (2, 0),
        // rotated by +90° in its convention (rows [c s; -s c]) is (0, -2), then offset
        let t = UvTransform {
            offset: [0.5, 1.0],
            rotation: std::f32::consts::FRAC_PI_2,
            scale: [2.0, 3.0],
        };
        let [u, v] = t.apply([1.0, 0.0]);
        assert!((u - 0.5).abs() < 1e-6 && (v - -1.0).abs() < 1e-6, "{u} {v}");
        // (0, 1) scaled is (0, 3), rotated (3, 0), offset (3.5, 1)
        let [u, v] = t.apply([0.0, 1.0]);
        assert!((u - 3.5).abs() < 1e-6 && (v - 1.0).abs() < 1e-6, "{u} {v}");
        assert_eq!(UvTransform::default().apply([0.25, 0.75]), [0.25, 0.75]);
    }

    #[test]
    fn sampler_codes_map_to_modes() {
        assert_eq!(Wrap::from_gltf(Some(33071)), Wrap::Clamp);
        assert_eq!(Wrap::from_gltf(Some(33648)), Wrap::Mirror);
        assert_eq!(Wrap::from_gltf(Some(10497)), Wrap::Repeat);
        assert_eq!(Wrap::from_gltf(None), Wrap::Repeat);
        assert_eq!(Wrap::from_gltf(Some(1)), Wrap::Repeat);
        assert_eq!(Filter::from_gltf(Some(9728)), Filter::Nearest);
        assert_eq!(Filter::from_gltf(Some(9986)), Filter::Nearest);
        assert_eq!(Filter::from_gltf(Some(9987)), Filter::Linear);
        assert_eq!(Filter::from_gltf(None), Filter::Linear);
    }

    #[test]
    fn mipmaps_average_in_linear_light_down_to_one_texel() {
        // black and white in a checker: half the light, which sRGB encodes as 188, not 128
        let rgba = [
            0, 0, 0, 255, 255, 255, 255, 255, 255, 255, 255, 255, 0, 0, 0, 0,
        ];
        let (size, level) = halve(&rgba, [2, 2]);
        assert_eq!(size, [1, 1]);
        // alpha: three opaque, one clear
        assert_eq!(level, [188, 188, 188, 191]);
        let image = decode("c.png", &png(5, 3, &[200; 60])).expect("decodes");
        let sizes: Vec<[u32; 2]> = (1..=image.mips.len())
            .map(|l| image.level_size(l))
            .collect();
        assert_eq!(sizes, [[2, 1], [1, 1]]);
        for (l, level) in image.mips.iter().enumerate() {
            let [w, h] = image.level_size(l + 1);
            assert_eq!(level.len(), (w * h * 4) as usize);
            assert!(level.iter().all(|&c| c == 200), "a flat image stays flat");
        }
        assert_eq!(mipmap_from_gltf(Some(9729)), None);
        assert_eq!(mipmap_from_gltf(Some(9985)), Some(Filter::Nearest));
        assert_eq!(mipmap_from_gltf(Some(9987)), Some(Filter::Linear));
        assert_eq!(mipmap_from_gltf(None), Some(Filter::Linear));
    }

    #[test]
    fn a_vertex_whose_corners_disagree_gets_a_copy() {
        // two triangles share the edge 1–2; vertex 2 has another coordinate in the second
        // (a seam), vertex 1 the same; triangle 2 is untextured
        let tris = [[0, 1, 2], [1, 3, 2], [2, 3, 4]];
        let a = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let b = [[1.0, 0.0], [1.0, 1.0], [0.5, 1.0]];
        let uv = world_uvs(5, &tris, &[Some(a), Some(b), None]);
        assert_eq!(uv.copies, [2]);
        assert_eq!(uv.num_world(), 5);
        assert_eq!(
            uv.uvs,
            [
                [0.0, 0.0],
                [1.0, 0.0],
                [0.0, 1.0],
                [1.0, 1.0],
                [0.0, 0.0],
                [0.5, 1.0]
            ]
        );
        assert_eq!(uv.remapped, [[(1, 1), (3, 3), (2, 5)]]);
        assert_eq!(uv.copies_of(0, 2), 0..0);
        assert_eq!(uv.copies_of(2, 3), 0..1);
        assert_eq!(uv.copies_of(3, 5), 1..1);
    }

    #[test]
    fn a_file_that_is_no_image_is_refused_with_its_name() {
        let e = decode("wood.png", b"not an image at all").unwrap_err();
        assert!(e.starts_with("wood.png: not a PNG or JPEG"), "{e}");
        let bytes = png(2, 1, &[255, 0, 0, 255, 0, 0, 255, 128]);
        let e = decode("cut.png", &bytes[..40]).unwrap_err();
        assert!(e.starts_with("cut.png: cannot decode"), "{e}");
        let image = decode("ok.png", &bytes).expect("a valid PNG");
        assert_eq!(image.size, [2, 1]);
        assert_eq!(image.rgba, [255, 0, 0, 255, 0, 0, 255, 128]);
    }

    /// A PNG of `w`×`h` RGBA texels, encoded by the image crate.
    pub fn png(w: u32, h: u32, rgba: &[u8]) -> Vec<u8> {
        let img = image::RgbaImage::from_raw(w, h, rgba.to_vec()).expect("w*h*4 bytes");
        let mut out = std::io::Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png)
            .expect("PNG encodes");
        out.into_inner()
    }
}
