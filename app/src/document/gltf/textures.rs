//! The base-colour textures of a glTF's materials, for the viewport (see
//! [`crate::document::texture`]): each material's `baseColorTexture` with its `texCoord` set,
//! its sampler and `KHR_texture_transform`; images from a GLB buffer view, a `data:` URI or a
//! file beside the source.

use super::{GltfSource, accessor, array, container, get_u64};
use crate::document::geometry::Geometry;
use crate::document::texture::{
    Appearance, Filter, ImageCache, Sampler, SurfaceTexture, UvTransform, Wrap, decode,
    mipmap_from_gltf,
};
use serde_json::Value;
use std::collections::HashMap;

/// A material's `baseColorTexture`: texture index, texture coordinate set, transform.
fn base_color_texture(material: &Value) -> Option<(usize, u32, UvTransform)> {
    let info = material
        .get("pbrMetallicRoughness")?
        .get("baseColorTexture")?;
    let index = get_u64(info, "index")? as usize;
    let mut texcoord = get_u64(info, "texCoord").unwrap_or(0) as u32;
    let mut transform = UvTransform::default();
    if let Some(t) = info
        .get("extensions")
        .and_then(|e| e.get("KHR_texture_transform"))
    {
        let pair = |key: &str, default: [f32; 2]| {
            t.get(key)
                .and_then(Value::as_array)
                .filter(|a| a.len() == 2)
                .and_then(|a| {
                    let x = a[0].as_f64()? as f32;
                    let y = a[1].as_f64()? as f32;
                    (x.is_finite() && y.is_finite()).then_some([x, y])
                })
                .unwrap_or(default)
        };
        transform.offset = pair("offset", [0.0; 2]);
        transform.scale = pair("scale", [1.0; 2]);
        transform.rotation = t
            .get("rotation")
            .and_then(Value::as_f64)
            .map(|r| r as f32)
            .filter(|r| r.is_finite())
            .unwrap_or(0.0);
        if let Some(tc) = get_u64(t, "texCoord") {
            texcoord = tc as u32;
        }
    }
    Some((index, texcoord, transform))
}

fn sampler(json: &Value, texture: &Value) -> Sampler {
    let Some(s) = get_u64(texture, "sampler").and_then(|s| array(json, "samplers").get(s as usize))
    else {
        return Sampler::default();
    };
    Sampler {
        wrap_u: Wrap::from_gltf(get_u64(s, "wrapS")),
        wrap_v: Wrap::from_gltf(get_u64(s, "wrapT")),
        mag: Filter::from_gltf(get_u64(s, "magFilter")),
        min: Filter::from_gltf(get_u64(s, "minFilter")),
        mipmap: mipmap_from_gltf(get_u64(s, "minFilter")),
    }
}

impl GltfSource {
    /// The image's bytes: a buffer view's, a `data:` URI's or a file's beside the source.
    fn image_bytes(&self, index: usize, name: &str) -> Result<Vec<u8>, String> {
        let image = array(&self.json, "images")
            .get(index)
            .ok_or_else(|| format!("{name} does not exist; drawn without it"))?;
        if let Some(uri) = image.get("uri").and_then(Value::as_str) {
            if uri.starts_with("data:") {
                return container::decode_data_uri(uri)
                    .map_err(|e| format!("{name}: {e}; drawn without it"));
            }
            let file = self.base_dir.join(container::percent_decode(uri));
            return crate::document::read::read_file(&file).map_err(|e| {
                format!(
                    "{name}: cannot read {} ({e}); drawn without it",
                    file.display()
                )
            });
        }
        let view = get_u64(image, "bufferView")
            .and_then(|v| array(&self.json, "bufferViews").get(v as usize))
            .ok_or_else(|| {
                format!("{name} has neither a uri nor a bufferView; drawn without it")
            })?;
        let buffer = get_u64(view, "buffer").and_then(|b| self.buffers.get(b as usize));
        let offset = get_u64(view, "byteOffset").unwrap_or(0) as usize;
        let length = get_u64(view, "byteLength").unwrap_or(0) as usize;
        buffer
            .and_then(|b| b.get(offset..offset.checked_add(length)?))
            .map(<[u8]>::to_vec)
            .ok_or_else(|| {
                format!("{name}: its buffer view lies outside the buffer; drawn without it")
            })
    }

    /// The textures of the file's materials and the world mesh's coordinates for them;
    /// `file` names the source in warnings.
    pub fn appearance(&self, geometry: &Geometry, file: &str) -> Appearance {
        let mut out = Appearance::default();
        let materials = array(&self.json, "materials");
        let textures = array(&self.json, "textures");
        let mut cache: ImageCache<usize> = ImageCache::default();
        let surfaces: Vec<Option<SurfaceTexture>> = (0..geometry.surfaces.len())
            .map(|s| {
                let (t, texcoord, transform) = base_color_texture(materials.get(s)?)?;
                let Some(texture) = textures.get(t) else {
                    out.warnings.push(format!(
                        "material {s} of {file} names texture {t}, which does not exist; \
                         drawn in its colour"
                    ));
                    return None;
                };
                let Some(source) = get_u64(texture, "source").map(|i| i as usize) else {
                    out.warnings.push(format!(
                        "texture {t} of {file} has no PNG or JPEG source (only an extension's \
                         image, which Kelvin Sculpt cannot decode); drawn in its colour"
                    ));
                    return None;
                };
                let name = match array(&self.json, "images")
                    .get(source)
                    .and_then(|i| i.get("uri"))
                    .and_then(Value::as_str)
                    .filter(|u| !u.starts_with("data:"))
                {
                    Some(uri) => format!("image {source} ({uri}) of {file}"),
                    None => format!("image {source} of {file}"),
                };
                let image = cache.get(&mut out, source, || {
                    decode(&name, &self.image_bytes(source, &name)?)
                })?;
                Some(SurfaceTexture {
                    image,
                    texcoord,
                    transform,
                    sampler: sampler(&self.json, texture),
                })
            })
            .collect();
        if surfaces.iter().all(Option::is_none) {
            out.surfaces = surfaces;
            return out;
        }
        // per triangle corner, each instance's coordinates of its surface's set
        let meshes = array(&self.json, "meshes");
        let mut read: HashMap<(usize, usize), Option<Vec<[f32; 2]>>> = HashMap::new();
        let mut corners = Vec::with_capacity(geometry.world_triangles.len());
        let mut world_t = 0usize;
        for (i, inst) in geometry.instances.iter().enumerate() {
            let n = inst.triangles.len();
            let surface = geometry.triangle_surface.get(world_t);
            let texture = surface.and_then(|s| surfaces.get(s as usize).copied().flatten());
            let set = &geometry.sets[inst.set];
            let uvs = texture.and_then(|tex| {
                let &(m, p) = self.instance_primitives.get(i)?;
                let key = format!("TEXCOORD_{}", tex.texcoord);
                let acc = meshes
                    .get(m)
                    .and_then(|mesh| array(mesh, "primitives").get(p))
                    .and_then(|prim| prim.get("attributes"))
                    .and_then(|a| get_u64(a, &key));
                let Some(acc) = acc else {
                    out.warnings.push(format!(
                        "mesh {m} primitive {p} of {file} has no {key} for its texture; drawn \
                         in its colour"
                    ));
                    return None;
                };
                let count = set.positions.len();
                let uv = read.entry((acc as usize, count)).or_insert_with(|| {
                    let uv = accessor::read_f32::<2>(&self.json, &self.buffers, acc as usize)
                        .ok()
                        .filter(|uv| {
                            uv.len() == count && uv.iter().flatten().all(|x| x.is_finite())
                        });
                    if uv.is_none() {
                        out.warnings.push(format!(
                            "accessor {acc} ({key} of mesh {m} primitive {p}) of {file} cannot \
                             be read as {count} texture coordinates; drawn in its colour"
                        ));
                    }
                    uv
                });
                Some((uv.clone()?, tex.transform))
            });
            for t in inst.triangles.clone() {
                corners.push(uvs.as_ref().map(|(uv, transform)| {
                    set.triangles[t].map(|v| transform.apply(uv[v as usize]))
                }));
            }
            world_t += n;
        }
        out.surfaces = surfaces;
        out.corners = corners;
        // instances of one mesh would say the same thing each
        let mut seen = std::collections::HashSet::new();
        out.warnings.retain(|w| seen.insert(w.clone()));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::{f32_bytes, glb};
    use crate::document::texture::tests::png;
    use crate::document::texture::{Filter, Wrap};
    use crate::document::{Document, Format};
    use serde_json::{Value, json};
    use std::path::Path;

    fn fixture(rel: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../assets/fixtures")
            .join(rel)
    }

    /// One triangle with two coordinate sets (set 1 is set 0 plus 10 in u), a 2×1 PNG as a
    /// `data:` URI, and `material` as the only material.
    fn triangle(material: Value) -> Vec<u8> {
        let positions = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let uv0 = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
        let uv1 = [10.0, 0.0, 11.0, 0.0, 10.0, 1.0];
        let mut bin = positions.clone();
        bin.extend(f32_bytes(&uv0));
        bin.extend(f32_bytes(&uv1));
        let image = png(2, 1, &[255, 0, 0, 255, 0, 0, 255, 255]);
        let uri = format!(
            "data:image/png;base64,{}",
            base64::Engine::encode(&base64::engine::general_purpose::STANDARD, &image)
        );
        let view = |offset: usize, length: usize| json!({"buffer": 0, "byteOffset": offset, "byteLength": length});
        let accessor = |view: usize, kind: &str| json!({"bufferView": view, "componentType": 5126, "count": 3, "type": kind});
        glb(
            json!({
                "asset": {"version": "2.0"},
                "scene": 0,
                "scenes": [{"nodes": [0]}],
                "nodes": [{"mesh": 0}],
                "meshes": [{"primitives": [{
                    "attributes": {"POSITION": 0, "TEXCOORD_0": 1, "TEXCOORD_1": 2},
                    "material": 0
                }]}],
                "materials": [material],
                "textures": [{"source": 0, "sampler": 0}],
                "samplers": [{"wrapS": 33648, "wrapT": 33071, "magFilter": 9728}],
                "images": [{"uri": uri}],
                "accessors": [
                    accessor(0, "VEC3"),
                    accessor(1, "VEC2"),
                    accessor(2, "VEC2"),
                ],
                "bufferViews": [view(0, 36), view(36, 24), view(60, 24)],
                "buffers": [{"byteLength": bin.len()}],
            }),
            &bin,
        )
    }

    fn open(bytes: Vec<u8>) -> Document {
        Document::from_bytes(Path::new("tri.glb"), Format::Glb, bytes, &mut |_| {})
            .expect("the test file loads")
    }

    fn textured(tex: Value) -> Value {
        json!({"pbrMetallicRoughness": {"baseColorTexture": tex}})
    }

    #[test]
    fn the_material_s_texcoord_picks_the_coordinate_set() {
        let set0 = open(triangle(textured(json!({"index": 0}))));
        let set1 = open(triangle(textured(json!({"index": 0, "texCoord": 1}))));
        let a = &set0.appearance;
        assert!(a.warnings.is_empty(), "{:?}", a.warnings);
        assert_eq!(a.images.len(), 1);
        assert_eq!(a.images[0].size, [2, 1]);
        assert_eq!(a.corners, [Some([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])]);
        assert_eq!(
            set1.appearance.corners,
            [Some([[10.0, 0.0], [11.0, 0.0], [10.0, 1.0]])]
        );
        assert_eq!(set1.appearance.surfaces[0].map(|t| t.texcoord), Some(1));
        // the sampler's modes, as written
        let s = a.surfaces[0].expect("textured").sampler;
        assert_eq!((s.wrap_u, s.wrap_v), (Wrap::Mirror, Wrap::Clamp));
        assert_eq!((s.mag, s.min), (Filter::Nearest, Filter::Linear));
        assert_eq!(s.mipmap, Some(Filter::Linear), "no minFilter: mipmapped");
    }

    #[test]
    fn the_texture_transform_applies_to_the_corners_and_may_pick_the_set() {
        let transform = json!({"offset": [0.25, 0.5], "scale": [2.0, 4.0], "texCoord": 1});
        let doc = open(triangle(textured(json!({
            "index": 0,
            "extensions": {"KHR_texture_transform": transform}
        }))));
        // set 1, scaled then offset: (10, 0) → (20.25, 0.5), (11, 0) → (22.25, 0.5),
        // (10, 1) → (20.25, 4.5)
        assert_eq!(
            doc.appearance.corners,
            [Some([[20.25, 0.5], [22.25, 0.5], [20.25, 4.5]])]
        );
    }

    #[test]
    fn a_missing_or_broken_image_falls_back_to_the_colour_with_a_warning() {
        for (uri, says) in [
            ("gone.png", "image 0 (gone.png) of tri.glb: cannot read"),
            (
                "data:image/png;base64,AAAA",
                "image 0 of tri.glb: not a PNG or JPEG",
            ),
        ] {
            let mut bytes = triangle(textured(json!({"index": 0})));
            // the same file with the image's URI replaced
            let mut doc = open(bytes.clone());
            let crate::document::Source::Gltf(src) = &mut doc.source else {
                panic!("a glTF source");
            };
            let mut json = src.json().clone();
            json["images"][0]["uri"] = uri.into();
            bytes = glb(json, &src.buffers[0]);
            let doc = open(bytes);
            let a = &doc.appearance;
            assert_eq!(a.surfaces, [None], "{uri}");
            assert!(!a.is_textured());
            assert_eq!(a.warnings.len(), 1, "{:?}", a.warnings);
            assert!(a.warnings[0].starts_with(says), "{:?}", a.warnings);
            assert!(
                a.warnings[0].ends_with("drawn without it"),
                "{:?}",
                a.warnings
            );
            // the surface keeps its factor (white) and the mesh loads whole
            assert_eq!(doc.geometry.surfaces[0].base_color, [1.0; 4]);
            assert_eq!(doc.geometry.world_triangles.len(), 1);
        }
    }

    #[test]
    fn the_milk_truck_draws_its_embedded_jpeg_and_the_transform_test_its_files() {
        let truck = Document::open(
            &fixture("CesiumMilkTruck/glTF-Binary/CesiumMilkTruck.glb"),
            &mut |_| {},
        )
        .expect("the truck loads");
        let a = &truck.appearance;
        assert!(a.warnings.is_empty(), "{:?}", a.warnings);
        assert_eq!(a.images.len(), 1, "two textures, one image");
        assert_eq!(a.images[0].size, [2048, 2048]);
        // wheels and truck textured, glass and trim in their colour
        let textured: Vec<bool> = a.surfaces.iter().map(Option::is_some).collect();
        assert_eq!(textured[..4], [true, true, false, false]);
        assert!(a.is_textured());

        let path = fixture("TextureTransformTest/glTF/TextureTransformTest.gltf");
        let test = Document::open(&path, &mut |_| {}).expect("the transform test loads");
        let a = &test.appearance;
        assert!(a.warnings.is_empty(), "{:?}", a.warnings);
        assert_eq!(a.images.len(), 5);
        let offset_u = a.surfaces[0].expect("textured");
        assert_eq!(offset_u.transform.offset, [0.5, 0.0]);
        let s = offset_u.sampler;
        assert_eq!((s.wrap_u, s.wrap_v), (Wrap::Clamp, Wrap::Clamp));
        assert_eq!(s.mipmap, None, "minFilter LINEAR: the full-size image only");
        // node 0 ("Offset U") draws TEXCOORD_0 shifted by half in u: read the coordinates
        // with the gltf crate and compare
        let (gdoc, buffers, _) = gltf::import(&path).expect("gltf imports it");
        let prim = gdoc.meshes().next().and_then(|m| m.primitives().next());
        let prim = prim.expect("a primitive");
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let uv: Vec<[f32; 2]> = reader
            .read_tex_coords(0)
            .expect("TEXCOORD_0")
            .into_f32()
            .collect();
        let indices: Vec<u32> = reader.read_indices().expect("indexed").into_u32().collect();
        let inst = &test.geometry.instances[0];
        assert_eq!(inst.label.split(" / ").next(), Some("Offset U"));
        for (t, tri) in indices.chunks_exact(3).enumerate() {
            let want = [0, 1, 2].map(|k| {
                let [u, v] = uv[tri[k] as usize];
                [u + 0.5, v]
            });
            // instance 0's triangles come first in the world mesh
            assert_eq!(a.corners[t], Some(want));
        }
    }
}
