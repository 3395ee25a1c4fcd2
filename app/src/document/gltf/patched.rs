//! The buffers an export writes: the source's own, borrowed, with the edited attributes
//! written over them on the way to the file. A 10M-vertex mesh's buffers are 360 MB: copying
//! them only to overwrite a third of their bytes cost a quarter of a second and that much
//! memory at the peak.
//!
//! Where a buffer must grow (a new view for a quantized or sparse attribute, a morph target,
//! a subdivided primitive), the buffers are copied once, the writes so far applied, and from
//! then on everything is written into the copy, as before.

use crate::document::shared::SharedBytes;
use std::borrow::Cow;
use std::io::Write;

/// float32 values written over a buffer's elements.
#[derive(Debug)]
struct Patch<'a> {
    buffer: usize,
    /// The first element's first byte.
    start: usize,
    /// Bytes from one element to the next.
    stride: usize,
    /// Floats per element.
    width: usize,
    values: Cow<'a, [f32]>,
}

impl Patch<'_> {
    fn count(&self) -> usize {
        self.values.len() / self.width.max(1)
    }

    /// The end of its last element's bytes (its start when it has none).
    fn end(&self) -> usize {
        match self.count() {
            0 => self.start,
            n => self.start + (n - 1) * self.stride + 4 * self.width,
        }
    }

    /// Writes its values into `block`, which holds the buffer's bytes from `base` on.
    fn write_into(&self, block: &mut [u8], base: usize) {
        let (width, element) = (self.width.max(1), 4 * self.width.max(1));
        let stride = self.stride.max(1);
        let block_end = base + block.len();
        if self.stride == element && cfg!(target_endian = "little") {
            // tightly packed: one copy of the bytes that fall in the block
            let bytes: &[u8] = bytemuck::cast_slice(&self.values[..]);
            let (from, to) = (self.start.max(base), self.end().min(block_end));
            if from < to {
                block[from - base..to - base]
                    .copy_from_slice(&bytes[from - self.start..to - self.start]);
            }
            return;
        }
        // the elements that overlap the block, whole or in part
        let first = match (base + 1).checked_sub(self.start + element) {
            None => 0,
            Some(d) => d.div_ceil(stride),
        };
        let past = block_end
            .saturating_sub(self.start)
            .div_ceil(stride)
            .min(self.count());
        for k in first..past {
            for (c, x) in self.values[k * width..(k + 1) * width].iter().enumerate() {
                let at = self.start + k * stride + 4 * c;
                for (i, b) in x.to_le_bytes().into_iter().enumerate() {
                    if let Some(slot) = (at + i).checked_sub(base).and_then(|o| block.get_mut(o)) {
                        *slot = b;
                    }
                }
            }
        }
    }
}

/// The buffers being exported (see the module docs).
#[derive(Debug)]
pub struct Buffers<'a> {
    source: &'a [SharedBytes],
    /// The copy, once one was needed.
    owned: Option<Vec<SharedBytes>>,
    /// The writes over `source`, in order (a later one wins where two meet).
    patches: Vec<Patch<'a>>,
}

/// Bytes a patched buffer goes to its file in.
const BLOCK: usize = 1 << 20;

impl<'a> Buffers<'a> {
    /// The source's buffers, unchanged.
    pub fn new(source: &'a [SharedBytes]) -> Self {
        Self {
            source,
            owned: None,
            patches: Vec::new(),
        }
    }

    /// The buffers as they read now, bytes written over them not included (those lie at the
    /// same places, so lengths and bounds are as checked here).
    pub fn current(&self) -> &[SharedBytes] {
        self.owned.as_deref().unwrap_or(self.source)
    }

    /// The buffers to change in place or to grow: copied from the source at the first call.
    pub fn owned(&mut self) -> &mut Vec<SharedBytes> {
        let patches = std::mem::take(&mut self.patches);
        let source = self.source;
        self.owned.get_or_insert_with(|| {
            let mut copy = source.to_vec();
            for p in &patches {
                if let Some(b) = copy.get_mut(p.buffer) {
                    p.write_into(std::sync::Arc::make_mut(b).as_mut_slice(), 0);
                }
            }
            copy
        })
    }

    /// Whether the buffers were copied (then write into [`Self::owned`]).
    pub fn is_owned(&self) -> bool {
        self.owned.is_some()
    }

    /// Writes `values` (`width` floats per element) over the elements of `buffer` that start
    /// at `start`, `stride` bytes apart (inside the buffer), on the way to the file or, once
    /// the buffers are copied, into the copy.
    pub fn write_f32(
        &mut self,
        buffer: usize,
        start: usize,
        stride: usize,
        width: usize,
        values: Cow<'a, [f32]>,
    ) {
        let patch = Patch {
            buffer,
            start,
            stride,
            width,
            values,
        };
        match &mut self.owned {
            Some(owned) => {
                if let Some(b) = owned.get_mut(buffer) {
                    patch.write_into(std::sync::Arc::make_mut(b).as_mut_slice(), 0);
                }
            }
            None => self.patches.push(patch),
        }
    }

    /// How many buffers there are.
    pub fn len(&self) -> usize {
        self.current().len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Buffer `i`'s length in bytes.
    pub fn byte_len(&self, i: usize) -> usize {
        self.current().get(i).map_or(0, |b| b.len())
    }

    /// Writes buffer `i`'s bytes to `out`: the source's, in blocks, with the patches that
    /// touch a block written over a copy of it; untouched blocks go straight from the source.
    pub fn write_buffer(&self, i: usize, out: &mut dyn Write) -> std::io::Result<()> {
        let Some(bytes) = self.current().get(i) else {
            return Ok(());
        };
        let patches: Vec<&Patch> = self.patches.iter().filter(|p| p.buffer == i).collect();
        if patches.is_empty() {
            return out.write_all(bytes);
        }
        let mut block = Vec::with_capacity(BLOCK.min(bytes.len()));
        for base in (0..bytes.len()).step_by(BLOCK) {
            let end = (base + BLOCK).min(bytes.len());
            let mut touching = patches
                .iter()
                .filter(|p| p.start < end && p.end() > base)
                .peekable();
            if touching.peek().is_none() {
                out.write_all(&bytes[base..end])?;
                continue;
            }
            block.clear();
            block.extend_from_slice(&bytes[base..end]);
            for p in touching {
                p.write_into(&mut block, base);
            }
            out.write_all(&block)?;
        }
        Ok(())
    }

    /// Buffer `i`'s bytes as one array (a `data:` URI's).
    pub fn to_vec(&self, i: usize) -> Vec<u8> {
        let mut out = Vec::with_capacity(self.byte_len(i));
        // (writing into a Vec cannot fail)
        let _ = self.write_buffer(i, &mut out);
        out
    }

    /// Writes every buffer, each at its offset in `bases` (zeros in between): a GLB's BIN
    /// chunk of merged buffers ([`super::container::merge_layout`]).
    pub fn write_merged(&self, bases: &[usize], out: &mut dyn Write) -> std::io::Result<()> {
        let mut at = 0;
        for (i, &base) in bases.iter().enumerate() {
            out.write_all(&vec![0; base.saturating_sub(at)])?;
            self.write_buffer(i, out)?;
            at = base.max(at) + self.byte_len(i);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Export, OutputKind, container, differential, test_util};
    use super::*;
    use crate::document::{Document, ExportOptions, Source};
    use glam::Vec3;
    use std::path::{Path, PathBuf};

    /// The bytes of `source` with every patch written, element by element, the plain way.
    fn by_hand(source: &[u8], patches: &[(usize, usize, usize, Vec<f32>)]) -> Vec<u8> {
        let mut out = source.to_vec();
        for (start, stride, width, values) in patches {
            for (k, el) in values.chunks(*width).enumerate() {
                for (c, x) in el.iter().enumerate() {
                    let at = start + k * stride + 4 * c;
                    out[at..at + 4].copy_from_slice(&x.to_le_bytes());
                }
            }
        }
        out
    }

    /// Interleaved and packed patches across block boundaries (elements cut in two
    /// included) give the bytes that writing each element in place gives, streamed, as one
    /// array, and in a copy.
    #[test]
    fn patches_stream_as_written_in_place() {
        let len = 2 * BLOCK + 1000;
        let source: Vec<u8> = (0..len).map(|i| (i * 7 % 251) as u8).collect();
        let n = (len - 64) / 28;
        let floats = |k: usize, w: usize| (0..n * w).map(|i| (i + k) as f32 * 0.5).collect();
        let patches = vec![
            // positions and normals interleaved at stride 28, a float of something else
            // between them and between elements
            (4usize, 28usize, 3usize, floats(1, 3)),
            (16, 28, 3, floats(2, 3)),
            // packed, over the middle block boundary, at an odd offset
            (BLOCK - 10, 12, 3, (0..99).map(|i| i as f32).collect()),
        ];
        // (the packed patch lands on bytes of the interleaved ones: applied later, it wins)
        let expected = by_hand(&source, &patches);
        let buffers = [SharedBytes::new(source)];
        let mut b = Buffers::new(&buffers);
        for (start, stride, width, values) in &patches {
            b.write_f32(0, *start, *stride, *width, Cow::Owned(values.clone()));
        }
        let mut streamed = Vec::new();
        b.write_buffer(0, &mut streamed).unwrap();
        assert!(streamed == expected, "streamed");
        assert!(b.to_vec(0) == expected, "as one array");
        assert!(*b.owned()[0] == expected, "copied");
        assert!(*buffers[0] != expected, "the source is untouched");
    }

    #[test]
    fn merged_buffers_sit_at_their_bases() {
        let buffers = [vec![1u8, 2, 3], vec![4u8; 5], vec![]].map(SharedBytes::new);
        let mut b = Buffers::new(&buffers);
        b.write_f32(1, 0, 4, 1, Cow::Owned(vec![f32::from_bits(0x0908_0706)]));
        let mut out = Vec::new();
        b.write_merged(&[0, 8, 16], &mut out).unwrap();
        assert_eq!(out, [1, 2, 3, 0, 0, 0, 0, 0, 6, 7, 8, 9, 4, 0, 0, 0]);
    }

    /// A GLB of two buffers: the BIN chunk (positions, indices) and a `data:` URI holding
    /// normals and tangents interleaved, so that edits land in the second buffer at a stride.
    fn two_buffers_glb() -> Vec<u8> {
        let positions = [
            0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0,
        ];
        let mut bin = test_util::f32_bytes(&positions);
        bin.extend(test_util::u16_bytes(&[0, 1, 2, 0, 2, 3]));
        let mut second = Vec::new();
        for _ in 0..4 {
            second.extend(test_util::f32_bytes(&[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0]));
        }
        let json = serde_json::json!({
            "asset": { "version": "2.0" },
            "scene": 0, "scenes": [{ "nodes": [0] }], "nodes": [{ "mesh": 0 }],
            "meshes": [{ "primitives": [{
                "attributes": { "POSITION": 0, "NORMAL": 2, "TANGENT": 3 }, "indices": 1 }] }],
            "buffers": [
                { "byteLength": bin.len() },
                { "byteLength": second.len(), "uri": container::encode_data_uri(&second) }
            ],
            "bufferViews": [
                { "buffer": 0, "byteOffset": 0, "byteLength": 48 },
                { "buffer": 0, "byteOffset": 48, "byteLength": 12 },
                { "buffer": 1, "byteOffset": 0, "byteLength": 112, "byteStride": 28 }
            ],
            "accessors": [
                { "bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                  "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 0.0] },
                { "bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR" },
                { "bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC3" },
                { "bufferView": 2, "byteOffset": 12, "componentType": 5126, "count": 4,
                  "type": "VEC4" }
            ]
        });
        container::write_glb(&json, &bin).unwrap()
    }

    /// Every file in `dir`, by name, with its bytes.
    fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
        let mut out: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| {
                let path = e.unwrap().path();
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                (name, std::fs::read(&path).unwrap())
            })
            .collect();
        out.sort();
        out
    }

    /// The export that writes the source's buffers with the edits patched in on the way gives
    /// the bytes of the one that copied the buffers and wrote into the copy, for GLB and
    /// .gltf output, on every fixture, the synthetic scene (quantized and sparse attributes:
    /// the copy is made there too, for their new views) and a file of two buffers.
    #[test]
    fn an_edited_export_writes_the_bytes_the_copying_export_wrote() {
        let root = std::env::temp_dir().join(format!("ks-patched-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let mut inputs: Vec<PathBuf> = differential::fixtures();
        for (name, bytes) in [
            ("synthetic.glb", test_util::synthetic().glb),
            ("two-buffers.glb", two_buffers_glb()),
        ] {
            std::fs::write(root.join(name), bytes).unwrap();
            inputs.push(root.join(name));
        }
        let mut compared = 0;
        for (n, path) in inputs.iter().enumerate() {
            // (the Draco samples do not open)
            let Ok(mut doc) = Document::open(path, &mut |_| {}) else {
                continue;
            };
            let g = &mut doc.geometry;
            for s in 0..g.sets.len() {
                for (v, p) in g.sets[s].positions.iter_mut().enumerate() {
                    if v % 3 != 1 {
                        *p += Vec3::new(0.01, -0.02, 0.005) * (1 + v % 5) as f32;
                    }
                }
                g.update_all_set_normals(s);
            }
            let Source::Gltf(src) = &doc.source else {
                continue;
            };
            for (ext, kind) in [("glb", OutputKind::Binary), ("gltf", OutputKind::Text)] {
                let written: Vec<_> = [false, true]
                    .map(|copy_first| {
                        let dir = root.join(format!("{n}-{ext}-{copy_first}"));
                        std::fs::create_dir_all(&dir).unwrap();
                        let how = Export {
                            kind,
                            overwrite: false,
                            copy_first,
                        };
                        let out = dir.join(format!("out.{ext}"));
                        let options = ExportOptions::default();
                        src.export_as(&doc.geometry, &out, how, &options, None)
                            .unwrap();
                        files(&dir)
                    })
                    .into();
                assert!(written[0] == written[1], "{} as .{ext}", path.display());
                compared += 1;
            }
        }
        assert!(compared >= 2 * 10, "{compared} exports compared");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
