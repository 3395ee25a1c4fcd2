//! OBJ and MTL files as lines of bytes, not text: old exporters write names and comments in
//! Latin-1 or another 8-bit code page, and an import must neither refuse them nor change a
//! byte of them on export. Keywords and numbers are ASCII, so they are read from the bytes
//! directly; names are decoded (lossily) only where they are shown.

use std::borrow::Cow;
use std::path::PathBuf;

/// One line: its bytes without the line break, and the break itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Line<'a> {
    /// The content, without the break.
    pub body: &'a [u8],
    /// `\n`, `\r\n`, a lone `\r` (classic Mac OS) or nothing (the last line).
    pub ending: &'a [u8],
}

/// The lines of `bytes`; `body` and `ending` of all lines put together are `bytes` again. A
/// UTF-8 byte-order mark stays in the first line's body (see [`fields`]).
pub fn lines(bytes: &[u8]) -> impl Iterator<Item = Line<'_>> {
    let mut rest = bytes;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let (end, len) = match rest.iter().position(|&b| b == b'\n' || b == b'\r') {
            None => (rest.len(), 0),
            Some(i) if rest[i] == b'\r' && rest.get(i + 1) == Some(&b'\n') => (i, 2),
            Some(i) => (i, 1),
        };
        let line = Line {
            body: &rest[..end],
            ending: &rest[end..end + len],
        };
        rest = &rest[end + len..];
        Some(line)
    })
}

/// Whitespace as OBJ separates fields (ASCII only: a byte ≥ 0x80 is part of a name).
fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n' | b'\x0b' | b'\x0c')
}

/// The UTF-8 byte-order mark some editors put at the start of a file.
const BOM: &[u8] = b"\xef\xbb\xbf";

/// The whitespace-separated fields of a line body; a leading byte-order mark is not part of
/// the first field (it would hide the first line's keyword).
pub fn fields(body: &[u8]) -> impl Iterator<Item = &[u8]> + Clone {
    body.strip_prefix(BOM)
        .unwrap_or(body)
        .split(|&b| is_space(b))
        .filter(|f| !f.is_empty())
}

/// Whether `field` holds whitespace, so it cannot be one OBJ field.
pub fn has_space(field: &[u8]) -> bool {
    field.iter().any(|&b| is_space(b))
}

/// A field for messages and the window: invalid UTF-8 shown as U+FFFD.
pub fn shown(field: &[u8]) -> Cow<'_, str> {
    String::from_utf8_lossy(field)
}

/// A field as a number; the error quotes it.
pub fn number<T: std::str::FromStr>(field: &[u8]) -> Result<T, String> {
    std::str::from_utf8(field)
        .ok()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| format!("'{}' is not a number", shown(field)))
}

/// Fields joined by single spaces, as a name that may hold spaces (`usemtl`, `newmtl`).
pub fn joined<'a>(fields: impl Iterator<Item = &'a [u8]>) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, f) in fields.enumerate() {
        if i > 0 {
            out.push(b' ');
        }
        out.extend_from_slice(f);
    }
    out
}

/// A file name from an OBJ or MTL as a path: on Unix the bytes are the name, whatever their
/// encoding; elsewhere names that are not UTF-8 are decoded lossily.
pub fn path_of(name: &[u8]) -> PathBuf {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        PathBuf::from(std::ffi::OsStr::from_bytes(name))
    }
    #[cfg(not(unix))]
    {
        PathBuf::from(shown(name).into_owned())
    }
}

/// A relative path as OBJ/MTL bytes, with `/` between components on every system.
pub fn bytes_of(path: &std::path::Path) -> Vec<u8> {
    let mut out = path.as_os_str().as_encoded_bytes().to_vec();
    if cfg!(windows) {
        for b in &mut out {
            if *b == b'\\' {
                *b = b'/';
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_keep_every_ending_and_rebuild_the_bytes() {
        let bytes = b"a\nb\r\nc\rd\r\r\ne";
        let got: Vec<Line<'_>> = lines(bytes).collect();
        let bodies: Vec<&[u8]> = got.iter().map(|l| l.body).collect();
        let endings: Vec<&[u8]> = got.iter().map(|l| l.ending).collect();
        assert_eq!(bodies, [&b"a"[..], b"b", b"c", b"d", b"", b"e"]);
        assert_eq!(endings, [&b"\n"[..], b"\r\n", b"\r", b"\r", b"\r\n", b""]);
        let rebuilt: Vec<u8> = got
            .iter()
            .flat_map(|l| [l.body, l.ending].concat())
            .collect();
        assert_eq!(rebuilt, bytes);
        assert_eq!(lines(b"").count(), 0);
    }

    #[test]
    fn fields_split_on_ascii_space_only_and_skip_a_bom() {
        let f: Vec<&[u8]> = fields(b"\xef\xbb\xbfusemtl  caf\xe9\tn\xa0x ").collect();
        assert_eq!(f, [&b"usemtl"[..], b"caf\xe9", b"n\xa0x"]);
        assert_eq!(shown(b"caf\xe9"), "caf\u{fffd}");
        assert_eq!(joined(fields(b"a  b c")), b"a b c");
    }

    #[test]
    fn numbers_are_read_from_bytes_and_bad_ones_quoted() {
        assert_eq!(number::<f32>(b"-1.5e-3"), Ok(-1.5e-3));
        assert_eq!(number::<i64>(b"-7"), Ok(-7));
        let err = number::<f32>(b"1\xe9").unwrap_err();
        assert_eq!(err, "'1\u{fffd}' is not a number");
    }

    #[cfg(unix)]
    #[test]
    fn names_that_are_not_utf8_stay_byte_exact_as_paths() {
        let p = path_of(b"mat\xe9riaux.mtl");
        assert_eq!(bytes_of(&p), b"mat\xe9riaux.mtl");
    }
}
