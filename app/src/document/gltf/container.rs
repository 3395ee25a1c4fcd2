//! The glTF containers: GLB chunks, `data:` URIs, percent-encoded relative URIs (and the
//! files they name, placed in the export), and moving buffers into a GLB's BIN chunk.

use crate::document::companions::{Companions, Referrer};
use crate::document::paths::is_absolute_reference;
use crate::document::save::Transaction;
use base64::Engine;
use serde_json::Value;

/// Which container to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// `.glb`: JSON and every buffer in one file.
    Binary,
    /// `.gltf`: JSON, with edited or binary buffers written beside it as `.bin` files.
    Text,
}

/// A glTF file split into its parts.
#[derive(Debug)]
pub struct Parsed {
    /// The JSON, numbers kept as their source text (serde_json's `arbitrary_precision`).
    pub json: Value,
    /// The JSON's bytes exactly as in the file (a GLB's JSON chunk with its padding), written
    /// back when an export leaves the JSON unchanged.
    pub json_text: Vec<u8>,
    /// The BIN chunk, if the file is a GLB that has one.
    pub bin: Option<Vec<u8>>,
    /// Whether the file was a GLB.
    pub was_binary: bool,
}

/// Splits a file into its JSON, its BIN chunk if it is a GLB, and whether it was one. A GLB's
/// BIN chunk is the file's own array with the header and JSON cut off the front (moved, not
/// copied: a 10M-vertex file is 360 MB).
pub fn parse_owned(mut bytes: Vec<u8>) -> Result<Parsed, String> {
    let mut parsed = parse_glb_json(&bytes)?;
    if let Some(bin) = parsed.bin_at.take() {
        bytes.truncate(bin.end);
        bytes.drain(..bin.start);
        parsed.parsed.bin = Some(bytes);
    }
    Ok(parsed.parsed)
}

/// [`parse_owned`] of a borrowed file (its BIN chunk copied).
#[cfg(test)]
pub fn parse(bytes: &[u8]) -> Result<Parsed, String> {
    let mut parsed = parse_glb_json(bytes)?;
    if let Some(bin) = parsed.bin_at.take() {
        parsed.parsed.bin = Some(bytes[bin].to_vec());
    }
    Ok(parsed.parsed)
}

/// What [`parse`] finds, the BIN chunk as where it lies in the file.
struct Located {
    parsed: Parsed,
    bin_at: Option<std::ops::Range<usize>>,
}

fn parse_glb_json(bytes: &[u8]) -> Result<Located, String> {
    if bytes.starts_with(b"glTF") {
        // the gltf crate subtracts the 12-byte header from the length it states unchecked
        let stated = bytes
            .get(8..12)
            .map(|l| u32::from_le_bytes([l[0], l[1], l[2], l[3]]));
        match stated {
            None => return Err("not a valid GLB: the file ends inside its 12-byte header".into()),
            Some(n) if n < 12 => {
                return Err(format!(
                    "not a valid GLB: its header says the file is {n} bytes, less than the \
                     header itself"
                ));
            }
            Some(_) => {}
        }
        let glb =
            gltf::binary::Glb::from_slice(bytes).map_err(|e| format!("not a valid GLB: {e}"))?;
        let json = serde_json::from_slice(&glb.json)
            .map_err(|e| format!("the GLB's JSON chunk is invalid: {e}"))?;
        // the chunk borrows from `bytes` (from_slice copies nothing): its place in them, or a
        // copy should it ever not lie there
        let mut bin = None;
        let mut bin_at = None;
        if let Some(b) = glb.bin.as_deref() {
            let start = (b.as_ptr() as usize).wrapping_sub(bytes.as_ptr() as usize);
            match bytes.get(start..start.saturating_add(b.len())) {
                Some(inside) if std::ptr::eq(inside, b) => bin_at = Some(start..start + b.len()),
                _ => bin = Some(b.to_vec()),
            }
        }
        Ok(Located {
            parsed: Parsed {
                json,
                json_text: glb.json.into_owned(),
                bin,
                was_binary: true,
            },
            bin_at,
        })
    } else {
        // say which of the two it is not, rather than report a binary file's JSON syntax
        match bytes.iter().find(|b| !b.is_ascii_whitespace()) {
            None => return Err("the file is empty".into()),
            Some(b'{') => {}
            Some(_) => {
                return Err(
                    "neither a GLB (it does not start with \"glTF\") nor glTF JSON (it does \
                     not start with '{')"
                        .into(),
                );
            }
        }
        let json: Value =
            serde_json::from_slice(bytes).map_err(|e| format!("not valid glTF JSON: {e}"))?;
        if !json.is_object() {
            return Err("not valid glTF JSON: the top level is not an object".into());
        }
        Ok(Located {
            parsed: Parsed {
                json,
                json_text: bytes.to_vec(),
                bin: None,
                was_binary: false,
            },
            bin_at: None,
        })
    }
}

/// Bytes of a `data:[mime];base64,…` URI.
pub fn decode_data_uri(uri: &str) -> Result<Vec<u8>, String> {
    let (_, payload) = uri
        .split_once(";base64,")
        .ok_or("only base64 data: URIs are supported")?;
    base64::engine::general_purpose::STANDARD
        .decode(payload)
        .map_err(|e| format!("bad base64 data: {e}"))
}

/// A `data:application/octet-stream;base64,…` URI for `bytes`.
pub fn encode_data_uri(bytes: &[u8]) -> String {
    format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(bytes)
    )
}

/// `%XX` escapes of a URI reference decoded to a path string.
pub fn percent_decode(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).ok();
            if let Some(b) = hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(b);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Escapes what a relative URI reference cannot hold literally.
pub fn percent_encode(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    for b in path.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/!$&'()*+,;=:@".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

/// Places the file a buffer's or image's relative `uri` names into the export (see
/// [`crate::document::companions`]), rewriting the URI where the name changes; `data:` URIs
/// are left alone, and so are absolute ones (with a warning).
pub fn place_uri(
    item: &mut Value,
    plan: &mut Companions,
    tx: &mut Transaction,
    here: Referrer<'_>,
    what: &str,
) {
    let Some(uri) = item.get("uri").and_then(Value::as_str) else {
        return;
    };
    if uri.starts_with("data:") {
        return;
    }
    let name = if is_absolute_reference(uri) {
        uri.to_owned()
    } else {
        percent_decode(uri)
    };
    if let Some(new) = plan.copy(tx, here, &name, what) {
        item["uri"] = percent_encode(&new).into();
    }
}

/// [`place_uri`] for every image.
pub fn place_images(
    json: &mut Value,
    plan: &mut Companions,
    tx: &mut Transaction,
    here: Referrer<'_>,
) {
    if let Some(images) = json.get_mut("images").and_then(Value::as_array_mut) {
        for (i, image) in images.iter_mut().enumerate() {
            place_uri(image, plan, tx, here, &format!("image {i}"));
        }
    }
}

/// Moves every buffer into buffer 0 (the BIN chunk), given their lengths: buffer views are
/// re-pointed and offset, the other buffers removed. Returns the JSON, where each buffer
/// starts in the BIN chunk (the next multiple of 8 after the one before) and its length.
pub fn merge_layout(mut json: Value, lens: &[usize]) -> (Value, Vec<usize>, usize) {
    let mut bases = Vec::with_capacity(lens.len());
    let mut end: usize = 0;
    for &len in lens {
        end = end.next_multiple_of(8);
        bases.push(end);
        end += len;
    }
    if let Some(views) = json.get_mut("bufferViews").and_then(Value::as_array_mut) {
        for v in views {
            let b = v.get("buffer").and_then(Value::as_u64).unwrap_or(0) as usize;
            let off = v.get("byteOffset").and_then(Value::as_u64).unwrap_or(0) as usize;
            let base = bases.get(b).copied().unwrap_or(0);
            v["buffer"] = 0.into();
            if base + off != 0 || v.get("byteOffset").is_some() {
                v["byteOffset"] = (base + off).into();
            }
        }
    }
    if !lens.is_empty() {
        let mut first = json["buffers"][0].clone();
        if let Some(o) = first.as_object_mut() {
            o.remove("uri");
            o.insert("byteLength".into(), end.into());
        }
        json["buffers"] = Value::Array(vec![first]);
    }
    (json, bases, end)
}

/// The BIN bytes of [`merge_layout`] as one array, each buffer copied to its base: how export
/// built them before it wrote them straight from the source (kept as the tests' oracle).
#[cfg(test)]
pub fn merged_bytes(buffers: &[crate::document::shared::SharedBytes], bases: &[usize]) -> Vec<u8> {
    let mut bin = Vec::new();
    for (b, &base) in buffers.iter().zip(bases) {
        bin.resize(base, 0);
        bin.extend_from_slice(b);
    }
    bin
}

/// A GLB file from JSON and BIN bytes (chunks padded as the spec requires).
pub fn write_glb(json: &Value, bin: &[u8]) -> Result<Vec<u8>, String> {
    let json_bytes = serde_json::to_vec(json).map_err(|e| e.to_string())?;
    write_glb_chunks(json_bytes, json, bin)
}

/// A GLB file from JSON bytes already serialised (padded with spaces to 4 bytes here), the
/// JSON they encode, and the BIN bytes.
pub fn write_glb_chunks(json_bytes: Vec<u8>, json: &Value, bin: &[u8]) -> Result<Vec<u8>, String> {
    let (head, tail) = glb_frame(json_bytes, json, bin.len())?;
    let mut out = head;
    out.extend_from_slice(bin);
    out.extend_from_slice(&tail);
    Ok(out)
}

/// What goes before and after the BIN bytes of a GLB: the header, the JSON chunk and the
/// BIN chunk's header, then the BIN chunk's zero padding to 4 bytes.
pub fn glb_frame(
    mut json_bytes: Vec<u8>,
    json: &Value,
    bin_len: usize,
) -> Result<(Vec<u8>, Vec<u8>), String> {
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let bin_padding = bin_len.next_multiple_of(4) - bin_len;
    let bin_chunk_len = bin_len + bin_padding;
    let has_bin = bin_len > 0
        || json
            .get("buffers")
            .and_then(Value::as_array)
            .is_some_and(|b| !b.is_empty());
    let total = 12 + 8 + json_bytes.len() + if has_bin { 8 + bin_chunk_len } else { 0 };
    let total = u32::try_from(total)
        .map_err(|_| "the scene is larger than 4 GiB, which GLB cannot hold".to_string())?;
    let mut head = Vec::with_capacity(28 + json_bytes.len());
    head.extend_from_slice(b"glTF");
    head.extend_from_slice(&2u32.to_le_bytes());
    head.extend_from_slice(&total.to_le_bytes());
    head.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    head.extend_from_slice(b"JSON");
    head.extend_from_slice(&json_bytes);
    let mut tail = Vec::new();
    if has_bin {
        head.extend_from_slice(&(bin_chunk_len as u32).to_le_bytes());
        head.extend_from_slice(b"BIN\0");
        tail.resize(bin_padding, 0);
    }
    Ok((head, tail))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_owned_glb_keeps_its_array_as_the_bin_chunk() {
        let bin: Vec<u8> = (0..=255u8).cycle().take(4000).collect();
        let json = serde_json::json!({ "asset": { "version": "2.0" },
                                       "buffers": [{ "byteLength": bin.len() }] });
        let file = write_glb(&json, &bin).unwrap();
        let borrowed = parse(&file).unwrap();
        let at = file.as_ptr();
        let owned = parse_owned(file).unwrap();
        assert_eq!(owned.bin.as_deref(), Some(&bin[..]));
        assert_eq!(
            owned.bin.as_ref().unwrap().as_ptr(),
            at,
            "moved, not copied"
        );
        assert_eq!(
            (owned.json, owned.json_text, owned.bin, owned.was_binary),
            (
                borrowed.json,
                borrowed.json_text,
                borrowed.bin,
                borrowed.was_binary
            )
        );
        let text = br#"{"asset":{"version":"2.0"}}"#.to_vec();
        let owned = parse_owned(text.clone()).unwrap();
        assert_eq!((owned.json_text, owned.bin), (text, None));
    }

    #[test]
    fn a_file_that_is_neither_glb_nor_json_says_so() {
        let garbage = [0x8f, 0x03, b'x', 0x00, 0xff, b'{'];
        let err = parse(&garbage).expect_err("garbage");
        assert!(
            err.starts_with("neither a GLB") && err.contains("nor glTF JSON"),
            "{err}"
        );
        assert_eq!(parse(b" \n\t").expect_err("blank"), "the file is empty");
        // text that starts like JSON still gets the JSON parser's own message
        let err = parse(b"{\"asset\": ").expect_err("cut short");
        assert!(err.starts_with("not valid glTF JSON: EOF"), "{err}");
        let text = b"  {\"asset\": {\"version\": \"2.0\"}}";
        assert_eq!(parse(text).expect("minimal glTF").json_text, text);
    }

    /// Found by the import_gltf fuzzer: a stated length under 12 overflowed in the gltf
    /// crate (a panic in debug builds).
    #[test]
    fn a_glb_header_that_states_less_than_itself_is_refused() {
        let mut glb = b"glTF\x02\0\0\0\x0b\0\0\0".to_vec();
        let err = parse(&glb).expect_err("length 11");
        assert!(err.contains("says the file is 11 bytes"), "{err}");
        glb.truncate(10);
        let err = parse(&glb).expect_err("cut short");
        assert!(err.contains("ends inside its 12-byte header"), "{err}");
    }

    #[test]
    fn percent_coding_round_trips() {
        let s = "my model/tex ture#1.png";
        assert_eq!(percent_decode(&percent_encode(s)), s);
        assert_eq!(percent_encode("a b.bin"), "a%20b.bin");
    }
}
