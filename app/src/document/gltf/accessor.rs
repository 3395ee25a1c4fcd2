//! Reading and writing glTF accessors by hand: every component type, normalisation,
//! interleaving (byteStride), sparse storage and `KHR_mesh_quantization`, with every offset
//! bounds-checked so a corrupt file is an error, never a panic.

use crate::document::shared::SharedBytes;
use serde_json::Value;

/// Component type codes of the glTF spec.
pub const FLOAT: u64 = 5126;

/// A problem with one accessor, phrased for the user.
pub type AccessorError = String;

fn get_u64(v: &Value, key: &str) -> Option<u64> {
    v.get(key).and_then(Value::as_u64)
}

fn component_size(component_type: u64) -> Result<usize, AccessorError> {
    Ok(match component_type {
        5120 | 5121 => 1,
        5122 | 5123 => 2,
        5125 | 5126 => 4,
        other => return Err(format!("unknown componentType {other}")),
    })
}

fn num_components(kind: &str) -> Result<usize, AccessorError> {
    Ok(match kind {
        "SCALAR" => 1,
        "VEC2" => 2,
        "VEC3" => 3,
        "VEC4" => 4,
        "MAT2" => 4,
        "MAT3" => 9,
        "MAT4" => 16,
        other => return Err(format!("unknown accessor type '{other}'")),
    })
}

/// Decodes one component at `bytes[0..size]` to f32, applying glTF normalisation.
fn decode(bytes: &[u8], component_type: u64, normalized: bool) -> f32 {
    let b = |n: usize| bytes[n];
    match component_type {
        5120 => {
            let x = b(0) as i8 as f32;
            if normalized { (x / 127.0).max(-1.0) } else { x }
        }
        5121 => {
            let x = b(0) as f32;
            if normalized { x / 255.0 } else { x }
        }
        5122 => {
            let x = i16::from_le_bytes([b(0), b(1)]) as f32;
            if normalized {
                (x / 32767.0).max(-1.0)
            } else {
                x
            }
        }
        5123 => {
            let x = u16::from_le_bytes([b(0), b(1)]) as f32;
            if normalized { x / 65535.0 } else { x }
        }
        5125 => u32::from_le_bytes([b(0), b(1), b(2), b(3)]) as f32,
        _ => f32::from_le_bytes([b(0), b(1), b(2), b(3)]),
    }
}

fn decode_index(bytes: &[u8], component_type: u64) -> u32 {
    match component_type {
        5121 => bytes[0] as u32,
        5123 => u16::from_le_bytes([bytes[0], bytes[1]]) as u32,
        _ => u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]),
    }
}

/// A file number as a `usize`, or an error naming it (a `u64` may not fit on 32-bit targets).
fn size(value: u64, what: &str) -> Result<usize, AccessorError> {
    usize::try_from(value).map_err(|_| format!("{what} {value} is too large"))
}

/// An optional non-negative integer field, as a `usize` (0 when absent).
fn offset_field(v: &Value, key: &str) -> Result<usize, AccessorError> {
    get_u64(v, key).map_or(Ok(0), |x| size(x, key))
}

/// Where an element array lives: the bytes of its buffer view, its stride and offset.
struct View<'a> {
    bytes: &'a [u8],
    stride: usize,
}

impl View<'_> {
    /// The bytes of element `i` onwards (in bounds for every `i < count` checked by [`view`]).
    fn element(&self, i: usize) -> &[u8] {
        &self.bytes[i * self.stride..]
    }
}

/// The checked view of `count` elements of `element_size` bytes at `offset` in bufferView
/// `view_index`: every number is checked against the bytes that really exist, with checked
/// arithmetic, so a `count` of 2³¹ over a 24-vertex buffer is an error before anything is
/// allocated from it.
fn view<'a>(
    json: &Value,
    buffers: &'a [SharedBytes],
    view_index: u64,
    offset: usize,
    element_size: usize,
    count: usize,
) -> Result<View<'a>, AccessorError> {
    let bv = json
        .get("bufferViews")
        .and_then(|v| v.get(usize::try_from(view_index).ok()?))
        .ok_or_else(|| format!("bufferView {view_index} does not exist"))?;
    let buffer = get_u64(bv, "buffer").ok_or("bufferView without a buffer")?;
    let data = usize::try_from(buffer)
        .ok()
        .and_then(|b| buffers.get(b))
        .ok_or_else(|| format!("bufferView {view_index} refers to missing buffer {buffer}"))?;
    let start = offset_field(bv, "byteOffset")?;
    let len = size(
        get_u64(bv, "byteLength").ok_or("bufferView without byteLength")?,
        "byteLength",
    )?;
    let stride = match get_u64(bv, "byteStride") {
        Some(s) => size(s, "byteStride")?,
        None => element_size,
    };
    if stride < element_size && count > 1 {
        return Err(format!(
            "bufferView {view_index} has byteStride {stride} < element size {element_size}"
        ));
    }
    let end = start.checked_add(len).filter(|&e| e <= data.len()).ok_or_else(|| {
        format!(
            "bufferView {view_index} (bytes {start}..{}) runs past the end of buffer {buffer} ({} bytes): truncated file?",
            start.saturating_add(len),
            data.len()
        )
    })?;
    let bytes = &data[start..end];
    if count > 0 {
        let needed = (count - 1)
            .checked_mul(stride)
            .and_then(|n| n.checked_add(offset))
            .and_then(|n| n.checked_add(element_size));
        match needed {
            Some(needed) if needed <= bytes.len() => {}
            _ => {
                return Err(format!(
                    "accessor of {count} elements of {element_size} bytes (stride {stride}, \
                     offset {offset}) needs more than the {} bytes of bufferView {view_index}",
                    bytes.len()
                ));
            }
        }
    }
    Ok(View {
        bytes: &bytes[offset.min(bytes.len())..],
        stride,
    })
}

/// Index of the accessor `index` in `json`, or an error.
pub fn accessor(json: &Value, index: usize) -> Result<&Value, AccessorError> {
    json.get("accessors")
        .and_then(|a| a.get(index))
        .ok_or_else(|| format!("accessor {index} does not exist"))
}

/// The parts of an accessor that say where its elements are.
struct Layout<'a> {
    acc: &'a Value,
    kind: &'a str,
    component_type: u64,
    component_size: usize,
    components: usize,
    count: usize,
}

impl Layout<'_> {
    fn element_size(&self) -> usize {
        self.component_size * self.components
    }
}

fn layout(acc: &Value) -> Result<Layout<'_>, AccessorError> {
    let component_type = get_u64(acc, "componentType").ok_or("accessor without componentType")?;
    let kind = acc
        .get("type")
        .and_then(Value::as_str)
        .ok_or("accessor without type")?;
    let count = size(
        get_u64(acc, "count").ok_or("accessor without count")?,
        "count",
    )?;
    Ok(Layout {
        acc,
        kind,
        component_type,
        component_size: component_size(component_type)?,
        components: num_components(kind)?,
        count,
    })
}

/// The dense elements of an accessor (its bufferView), or `None` for one without a bufferView
/// (all zeros, as the spec says). Such zeros are backed by no bytes at all, so their size is
/// limited to what the file's buffers hold, or 1 MiB where they hold less (a small file with a
/// sparse morph target over zeros is valid): a file cannot make us allocate much more than it
/// could have stored.
/// The most zero bytes an accessor without a bufferView may stand for in a file whose
/// buffers are smaller (see [`dense`]).
const ZEROS_FLOOR: usize = 1 << 20;

fn dense<'a>(
    json: &Value,
    buffers: &'a [SharedBytes],
    index: usize,
    l: &Layout<'_>,
) -> Result<Option<View<'a>>, AccessorError> {
    match get_u64(l.acc, "bufferView") {
        Some(bv) => {
            let offset = offset_field(l.acc, "byteOffset")?;
            view(json, buffers, bv, offset, l.element_size(), l.count).map(Some)
        }
        None => {
            let held: usize = buffers
                .iter()
                .map(|b| b.len())
                .sum::<usize>()
                .max(ZEROS_FLOOR);
            match l.count.checked_mul(l.element_size()) {
                Some(bytes) if bytes <= held => Ok(None),
                _ => Err(format!(
                    "accessor {index} has no bufferView and {} elements, more than the file's \
                     buffers ({held} bytes) could hold",
                    l.count
                )),
            }
        }
    }
}

/// An accessor's sparse substitutions: `(element index, bytes of its new value)` for each,
/// every one checked in range; empty when it is not sparse.
fn sparse_entries<'a>(
    json: &Value,
    buffers: &'a [SharedBytes],
    l: &Layout<'_>,
) -> Result<Vec<(usize, &'a [u8])>, AccessorError> {
    let Some(sparse) = l.acc.get("sparse") else {
        return Ok(Vec::new());
    };
    let n = size(
        get_u64(sparse, "count").ok_or("sparse without count")?,
        "sparse count",
    )?;
    if n > l.count {
        return Err(format!(
            "sparse count {n} is larger than the accessor's count {}",
            l.count
        ));
    }
    let idx = sparse.get("indices").ok_or("sparse without indices")?;
    let vals = sparse.get("values").ok_or("sparse without values")?;
    let ict = get_u64(idx, "componentType").ok_or("sparse indices without componentType")?;
    if !matches!(ict, 5121 | 5123 | 5125) {
        return Err(format!(
            "sparse indices have componentType {ict}, not an unsigned integer"
        ));
    }
    let ics = component_size(ict)?;
    let iv = view(
        json,
        buffers,
        get_u64(idx, "bufferView").ok_or("sparse indices without bufferView")?,
        offset_field(idx, "byteOffset")?,
        ics,
        n,
    )?;
    let es = l.element_size();
    let vv = view(
        json,
        buffers,
        get_u64(vals, "bufferView").ok_or("sparse values without bufferView")?,
        offset_field(vals, "byteOffset")?,
        es,
        n,
    )?;
    // sparse index and value arrays are tightly packed, whatever the views' byteStride
    (0..n)
        .map(|k| {
            let target = decode_index(&iv.bytes[k * ics..], ict) as usize;
            if target >= l.count {
                return Err(format!(
                    "sparse index {target} out of range (count {})",
                    l.count
                ));
            }
            Ok((target, &vv.bytes[k * es..(k + 1) * es]))
        })
        .collect()
}

/// Reads accessor `index` as `count × N` floats (dequantised, sparse applied).
pub fn read_f32<const N: usize>(
    json: &Value,
    buffers: &[SharedBytes],
    index: usize,
) -> Result<Vec<[f32; N]>, AccessorError> {
    let l = layout(accessor(json, index)?)?;
    if l.components != N {
        return Err(format!(
            "accessor {index} is {}, expected {N} components",
            l.kind
        ));
    }
    let (ct, cs) = (l.component_type, l.component_size);
    let normalized = l
        .acc
        .get("normalized")
        .and_then(Value::as_bool)
        .unwrap_or(false);
    let element = |bytes: &[u8]| -> [f32; N] {
        std::array::from_fn(|c| decode(&bytes[c * cs..], ct, normalized))
    };
    // every check, dense and sparse, before the first allocation sized by `count`
    let dense = dense(json, buffers, index, &l)?;
    let sparse = sparse_entries(json, buffers, &l)?;
    let mut out: Vec<[f32; N]> = match dense {
        Some(v) => (0..l.count).map(|i| element(v.element(i))).collect(),
        None => vec![[0.0; N]; l.count],
    };
    for (target, bytes) in sparse {
        out[target] = element(bytes);
    }
    Ok(out)
}

/// Where accessor `index`'s elements lie when they are stored as one tightly packed run
/// (a bufferView, no stride gaps, not sparse), checked as reading checks them: its buffer and
/// byte range. What the bytes mean (component type, normalisation) is not looked at.
pub fn packed_range(
    json: &Value,
    buffers: &[SharedBytes],
    index: usize,
) -> Option<(usize, std::ops::Range<usize>)> {
    let l = layout(accessor(json, index).ok()?).ok()?;
    if l.acc.get("sparse").is_some() {
        return None;
    }
    let bv_index = get_u64(l.acc, "bufferView")?;
    let offset = offset_field(l.acc, "byteOffset").ok()?;
    let v = view(json, buffers, bv_index, offset, l.element_size(), l.count).ok()?;
    if v.stride != l.element_size() && l.count > 1 {
        return None;
    }
    let bv = json
        .get("bufferViews")?
        .get(usize::try_from(bv_index).ok()?)?;
    let buffer = usize::try_from(get_u64(bv, "buffer")?).ok()?;
    let start = offset_field(bv, "byteOffset").ok()?.checked_add(offset)?;
    Some((
        buffer,
        start..start.checked_add(l.count * l.element_size())?,
    ))
}

/// Reads an index accessor (u8, u16 or u32 scalars), sparse substitutions applied.
pub fn read_indices(
    json: &Value,
    buffers: &[SharedBytes],
    index: usize,
) -> Result<Vec<u32>, AccessorError> {
    let l = layout(accessor(json, index)?)?;
    let ct = l.component_type;
    if !matches!(ct, 5121 | 5123 | 5125) || l.components != 1 {
        return Err(format!(
            "index accessor {index} is {} of componentType {ct}, not unsigned integer scalars",
            l.kind
        ));
    }
    let dense = dense(json, buffers, index, &l)?;
    let sparse = sparse_entries(json, buffers, &l)?;
    let mut out: Vec<u32> = match dense {
        Some(v) => (0..l.count)
            .map(|i| decode_index(v.element(i), ct))
            .collect(),
        None => vec![0; l.count],
    };
    for (target, bytes) in sparse {
        out[target] = decode_index(bytes, ct);
    }
    Ok(out)
}

/// The bytes of buffer `buffer` (of `len` bytes) that accessor `acc` reads, as runs
/// `(start, stride, element size, count)`: its elements and its sparse indices and values.
/// `None` when its numbers do not describe bytes inside the buffer.
fn runs(json: &Value, acc: &Value, buffer: u64, len: usize) -> Option<Vec<[usize; 4]>> {
    let l = layout(acc).ok()?;
    let mut out = Vec::new();
    let mut run = |view: u64, offset: usize, stride: Option<usize>, es: usize, n: usize| {
        let bv = json.get("bufferViews")?.get(usize::try_from(view).ok()?)?;
        if get_u64(bv, "buffer")? != buffer {
            return Some(());
        }
        let stride = stride.unwrap_or_else(|| get_u64(bv, "byteStride").map_or(es, |s| s as usize));
        let start = offset_field(bv, "byteOffset").ok()?.checked_add(offset)?;
        let end = n.checked_sub(1).map_or(Some(start), |k| {
            k.checked_mul(stride)?.checked_add(start)?.checked_add(es)
        })?;
        (end <= len).then(|| out.push([start, stride, es, n]))
    };
    if let Some(v) = get_u64(acc, "bufferView") {
        run(
            v,
            offset_field(acc, "byteOffset").ok()?,
            None,
            l.element_size(),
            l.count,
        )?;
    }
    if let Some(sparse) = acc.get("sparse") {
        let n = size(get_u64(sparse, "count")?, "").ok()?;
        let idx = sparse.get("indices")?;
        let ics = component_size(get_u64(idx, "componentType")?).ok()?;
        run(
            get_u64(idx, "bufferView")?,
            offset_field(idx, "byteOffset").ok()?,
            Some(ics),
            ics,
            n,
        )?;
        let vals = sparse.get("values")?;
        let es = l.element_size();
        run(
            get_u64(vals, "bufferView")?,
            offset_field(vals, "byteOffset").ok()?,
            Some(es),
            es,
            n,
        )?;
    }
    Some(out)
}

/// The bytes a run `[start, stride, element size, count]` reaches: from its first element's
/// first byte to its last element's last.
fn run_span([start, stride, es, n]: [usize; 4]) -> std::ops::Range<usize> {
    start..n.checked_sub(1).map_or(start, |k| start + k * stride + es)
}

/// Whether accessor `index`'s elements share a byte with anything else the file reads from
/// its buffer (another accessor, a sparse part, an image's bufferView): writing it in place
/// would then change that too. Interleaved attributes share a bufferView but no bytes.
///
/// Only data whose span meets the accessor's own is looked at, byte by byte and only over
/// that span (a map of the whole buffer was as large as the buffer: 360 MB at 10M vertices).
fn aliases_other_data(json: &Value, index: usize, acc: &Value) -> bool {
    let Some(buffer) = get_u64(acc, "bufferView")
        .and_then(|v| json.get("bufferViews")?.get(usize::try_from(v).ok()?))
        .and_then(|bv| get_u64(bv, "buffer"))
    else {
        return true;
    };
    let Some(len) = json
        .get("buffers")
        .and_then(|b| b.get(usize::try_from(buffer).ok()?))
        .and_then(|b| get_u64(b, "byteLength"))
        .and_then(|l| usize::try_from(l).ok())
    else {
        return true;
    };
    let Some(own) = runs(json, acc, buffer, len) else {
        return true;
    };
    let lo = own.iter().map(|&r| run_span(r).start).min().unwrap_or(0);
    let hi = own.iter().map(|&r| run_span(r).end).max().unwrap_or(0);
    if lo >= hi {
        return false;
    }
    let meets = |r: &[usize; 4]| {
        let span = run_span(*r);
        span.start < hi && span.end > lo
    };
    let mut others: Vec<[usize; 4]> = Vec::new();
    let accessors = json.get("accessors").and_then(Value::as_array);
    for (i, other) in accessors.into_iter().flatten().enumerate() {
        if i != index {
            let found = runs(json, other, buffer, len).unwrap_or_default();
            others.extend(found.into_iter().filter(meets));
        }
    }
    let views = json.get("bufferViews").and_then(Value::as_array);
    let image_views = json
        .get("images")
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(|im| get_u64(im, "bufferView"));
    for v in image_views {
        let bv = views.and_then(|vs| vs.get(usize::try_from(v).ok()?));
        if let Some(bv) = bv.filter(|bv| get_u64(bv, "buffer") == Some(buffer)) {
            let start = offset_field(bv, "byteOffset").unwrap_or(usize::MAX);
            let n = get_u64(bv, "byteLength").and_then(|l| usize::try_from(l).ok());
            match n.and_then(|n| start.checked_add(n)).filter(|&e| e <= len) {
                Some(end) if end > start => {
                    others.extend(Some([start, end - start, end - start, 1]).filter(meets))
                }
                Some(_) => {}
                None => return true,
            }
        }
    }
    if others.is_empty() {
        return false;
    }
    // each element's bytes within lo..hi, as ranges of the map
    let elements = |[start, stride, es, n]: [usize; 4]| {
        let stride = stride.max(1);
        let first = (lo + 1)
            .checked_sub(start + es)
            .map_or(0, |d| d.div_ceil(stride));
        let past = hi.saturating_sub(start).div_ceil(stride).min(n);
        (first..past).filter_map(move |k| {
            let a = (start + k * stride).max(lo);
            let b = (start + k * stride + es).min(hi);
            (a < b).then(|| a - lo..b - lo)
        })
    };
    let mut used = vec![false; hi - lo];
    for r in others {
        elements(r).for_each(|e| used[e].fill(true));
    }
    own.into_iter()
        .any(|r| elements(r).any(|e| used[e].contains(&true)))
}

/// Whether accessor `index` can be overwritten in place with float32 data of N components:
/// plain float32, not sparse, and sharing no byte with other data (found by the round-trip
/// fuzzer: a POSITION accessor over the bytes of an index accessor broke the indices).
pub fn writable_in_place<const N: usize>(json: &Value, index: usize) -> bool {
    accessor(json, index).is_ok_and(|acc| {
        get_u64(acc, "componentType") == Some(FLOAT)
            && get_u64(acc, "bufferView").is_some()
            && acc.get("sparse").is_none()
            && acc
                .get("type")
                .and_then(Value::as_str)
                .and_then(|k| num_components(k).ok())
                == Some(N)
            && !aliases_other_data(json, index, acc)
    })
}

/// Where `count` float32 elements of N components written over accessor `index` lie, checked
/// as reading checks them: (buffer, first byte, stride).
pub fn in_place_target<const N: usize>(
    json: &Value,
    buffers: &[SharedBytes],
    index: usize,
    count: usize,
) -> Result<(usize, usize, usize), AccessorError> {
    let acc = accessor(json, index)?;
    let bv_index = get_u64(acc, "bufferView").ok_or("no bufferView")?;
    let bv = &json["bufferViews"][bv_index as usize];
    let buffer = get_u64(bv, "buffer").ok_or("bufferView without a buffer")? as usize;
    let acc_offset = get_u64(acc, "byteOffset").unwrap_or(0) as usize;
    // the same bounds checks as reading
    let stride = view(json, buffers, bv_index, acc_offset, 4 * N, count)?.stride;
    let start = get_u64(bv, "byteOffset").unwrap_or(0) as usize + acc_offset;
    Ok((buffer, start, stride))
}

/// Overwrites a plain float32 accessor's elements where they are (keeping the layout).
pub fn write_in_place<const N: usize>(
    json: &Value,
    buffers: &mut [SharedBytes],
    index: usize,
    data: &[[f32; N]],
) -> Result<usize, AccessorError> {
    let (buffer, start, stride) = in_place_target::<N>(json, buffers, index, data.len())?;
    let bytes = std::sync::Arc::make_mut(&mut buffers[buffer]);
    for (i, el) in data.iter().enumerate() {
        for (c, x) in el.iter().enumerate() {
            let at = start + i * stride + c * 4;
            bytes[at..at + 4].copy_from_slice(&x.to_le_bytes());
        }
    }
    Ok(buffer)
}

/// Writes float32 data to a new tightly packed bufferView at the end of buffer 0 and points
/// accessor `index` at it (dropping sparse storage and normalisation).
pub fn write_new_view<const N: usize>(
    json: &mut Value,
    buffers: &mut Vec<SharedBytes>,
    index: usize,
    data: &[[f32; N]],
) {
    if buffers.is_empty() {
        buffers.push(SharedBytes::default());
        json["buffers"] = serde_json::json!([{ "byteLength": 0 }]);
    }
    let bin = std::sync::Arc::make_mut(&mut buffers[0]);
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let offset = bin.len();
    for el in data {
        for x in el {
            bin.extend_from_slice(&x.to_le_bytes());
        }
    }
    let len = bin.len() - offset;
    json["buffers"][0]["byteLength"] = bin.len().into();
    let views = json.as_object_mut().map(|o| {
        o.entry("bufferViews")
            .or_insert_with(|| Value::Array(vec![]))
    });
    // ARRAY_BUFFER: these views only ever hold vertex attributes
    let new_view = serde_json::json!({ "buffer": 0, "byteOffset": offset, "byteLength": len, "target": 34962 });
    let view_index = match views.and_then(Value::as_array_mut) {
        Some(v) => {
            v.push(new_view);
            v.len() - 1
        }
        None => return,
    };
    let acc = &mut json["accessors"][index];
    if let Some(obj) = acc.as_object_mut() {
        obj.remove("sparse");
        obj.remove("normalized");
        obj.remove("byteOffset");
        obj.insert("bufferView".into(), view_index.into());
        obj.insert("componentType".into(), FLOAT.into());
    }
}

/// Sets accessor `index`'s min and max to the bounds of `data`.
pub fn set_bounds<const N: usize>(json: &mut Value, index: usize, data: &[[f32; N]]) {
    let mut lo = [f32::INFINITY; N];
    let mut hi = [f32::NEG_INFINITY; N];
    for el in data {
        for c in 0..N {
            lo[c] = lo[c].min(el[c]);
            hi[c] = hi[c].max(el[c]);
        }
    }
    if data.is_empty() {
        return;
    }
    let acc = &mut json["accessors"][index];
    acc["min"] = lo.iter().map(|&x| Value::from(x as f64)).collect();
    acc["max"] = hi.iter().map(|&x| Value::from(x as f64)).collect();
}
