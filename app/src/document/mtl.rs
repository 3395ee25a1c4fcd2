//! Material libraries (`.mtl`) in an OBJ export: the texture files a library names, and the
//! library with some of them renamed. tobj reads the library; the rewrite is done here, line
//! by line, so that every byte but the renamed file names stays as it was.

use super::companions::{Companions, Referrer};
use super::save::{Transaction, folder_of};
use std::collections::HashMap;
use std::path::Path;

/// Whether a statement's last argument is a texture file: `map_*`, `bump`, `disp`, `decal`,
/// `refl` (any case).
fn is_map_keyword(keyword: &str) -> bool {
    let k = keyword.to_ascii_lowercase();
    k.starts_with("map_") || matches!(k.as_str(), "bump" | "disp" | "decal" | "refl")
}

/// How many arguments a texture option takes, at most (the `-o`/`-s`/`-t` vectors take one
/// to three numbers).
fn option_arity(option: &str) -> usize {
    match option {
        "-mm" => 2,
        "-o" | "-s" | "-t" => 3,
        _ => 1,
    }
}

/// The byte range of the file name in a map statement's arguments (what follows the
/// keyword): after any options such as `-s 1 1 1` or `-clamp on`, to the end of the line
/// (a name may hold spaces), trailing blanks excluded.
pub fn file_range(args: &str) -> Option<std::ops::Range<usize>> {
    let tokens: Vec<(usize, &str)> = args
        .split_whitespace()
        .map(|t| (t.as_ptr() as usize - args.as_ptr() as usize, t))
        .collect();
    let mut i = 0;
    while let Some(&(_, t)) = tokens.get(i) {
        if !t.starts_with('-') || t.len() < 2 || t[1..].parse::<f64>().is_ok() {
            break;
        }
        let arity = option_arity(t);
        i += 1;
        // vectors take as many numbers as follow (up to three); other options one word each
        let numeric = matches!(t, "-o" | "-s" | "-t" | "-mm");
        let mut taken = 0;
        while taken < arity
            && let Some(&(_, a)) = tokens.get(i)
            && (!numeric || a.parse::<f64>().is_ok())
            && i + 1 < tokens.len()
        {
            i += 1;
            taken += 1;
        }
    }
    let &(start, _) = tokens.get(i)?;
    Some(start..args.trim_end().len())
}

/// The file name in a map statement's arguments (see [`file_range`]).
pub fn file_name(args: &str) -> Option<&str> {
    file_range(args).map(|r| &args[r])
}

/// The line's map statement, if it is one: (offset of the arguments in `line`, arguments).
fn map_statement(line: &str) -> Option<(usize, &str)> {
    let body = line.trim_start();
    let keyword = body.split_whitespace().next()?;
    if !is_map_keyword(keyword) {
        return None;
    }
    let at = line.len() - body.len() + keyword.len();
    Some((at, &line[at..]))
}

/// The texture files a library names, in order, each once. tobj lists each material's maps;
/// it keeps one value per unknown keyword, so a statement that may repeat (`refl -type
/// cube_top …`) is also read from the lines. `Err` says why tobj could not read the library
/// (the lines are still read).
pub fn textures(bytes: &[u8]) -> (Vec<String>, Result<(), String>) {
    let text = String::from_utf8_lossy(bytes);
    let mut names: Vec<String> = Vec::new();
    let mut add = |value: &str| {
        if let Some(name) = file_name(value)
            && !names.iter().any(|n| n == name)
        {
            names.push(name.to_owned());
        }
    };
    let parsed = tobj::load_mtl_buf(&mut std::io::Cursor::new(text.as_bytes()));
    let status = match &parsed {
        Ok((materials, _)) => {
            for m in materials {
                let known = [
                    &m.ambient_texture,
                    &m.diffuse_texture,
                    &m.specular_texture,
                    &m.normal_texture,
                    &m.shininess_texture,
                    &m.dissolve_texture,
                ];
                for value in known.into_iter().flatten() {
                    add(value);
                }
                let mut other: Vec<(&String, &String)> = m
                    .unknown_param
                    .iter()
                    .filter(|(k, _)| is_map_keyword(k))
                    .collect();
                other.sort();
                for (_, value) in other {
                    add(value);
                }
            }
            Ok(())
        }
        Err(e) => Err(e.to_string()),
    };
    for line in text.lines() {
        if let Some((_, args)) = map_statement(line) {
            add(args);
        }
    }
    (names, status)
}

/// The library with each map statement whose file is in `renamed` pointing at the new name;
/// every other byte (options, comments, line endings, lines that are not UTF-8) unchanged.
pub fn rewrite(bytes: &[u8], renamed: &HashMap<String, String>) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len() + 64);
    for raw in bytes.split_inclusive(|&b| b == b'\n') {
        let body_len = raw.len()
            - raw
                .iter()
                .rev()
                .take_while(|&&b| b == b'\n' || b == b'\r')
                .count();
        let (body, ending) = raw.split_at(body_len);
        let replaced = std::str::from_utf8(body).ok().and_then(|line| {
            let (at, args) = map_statement(line)?;
            let range = file_range(args)?;
            let new = renamed.get(&args[range.clone()])?;
            let (start, end) = (at + range.start, at + range.end);
            Some(format!("{}{new}{}", &line[..start], &line[end..]))
        });
        match replaced {
            Some(line) => out.extend_from_slice(line.as_bytes()),
            None => out.extend_from_slice(body),
        }
        out.extend_from_slice(ending);
    }
    out
}

/// Places the library `name` that `referrer` (an OBJ named `obj`) refers to, with the
/// textures it names, into `tx`: copied byte for byte where no texture is renamed, else
/// written with its map lines rewritten (under a new name if its place is the source library
/// itself, which an export must not change). Returns the new `mtllib` name, if it changes.
pub fn place_library(
    plan: &mut Companions,
    tx: &mut Transaction,
    referrer: Referrer<'_>,
    name: &str,
    obj: &str,
) -> Option<String> {
    let lib = plan.locate(referrer, name, &format!("material library of {obj}"))?;
    if !lib.first {
        return lib.reference;
    }
    let shown = lib.source.display().to_string();
    let bytes = match std::fs::read(&lib.source) {
        Ok(b) => b,
        Err(e) => {
            plan.warn(format!(
                "{shown}: cannot read the library ({e}); its textures are not copied"
            ));
            if !lib.in_place {
                tx.copy(plan.path(&lib.target), lib.source.clone());
            }
            return lib.reference;
        }
    };
    let (names, status) = textures(&bytes);
    if let Err(why) = status {
        plan.warn(format!(
            "{shown}: the library could not be fully read ({why}); its map lines were read \
             one by one"
        ));
    }
    let source_dir = folder_of(&lib.source).to_path_buf();
    let target_dir = lib.target.parent().unwrap_or(Path::new("")).to_path_buf();
    let here = Referrer {
        source_dir: &source_dir,
        target_dir: &target_dir,
    };
    let mut renamed = HashMap::new();
    for texture in names {
        let what = format!("texture of {shown}");
        if let Some(new) = plan.copy(tx, here, &texture, &what) {
            renamed.insert(texture, new);
        }
    }
    if renamed.is_empty() {
        if !lib.in_place {
            tx.copy(plan.path(&lib.target), lib.source.clone());
        }
        return lib.reference;
    }
    let rewritten = rewrite(&bytes, &renamed);
    if lib.in_place {
        // beside its source: the source library stays as it is, the export gets its own
        let base = lib.target.file_name().map_or_else(
            || "materials.mtl".into(),
            |n| n.to_string_lossy().into_owned(),
        );
        let target = plan.generated(&target_dir, &base);
        tx.write(plan.path(&target), rewritten);
        return Some(super::paths::relative_name(Path::new(""), &target));
    }
    tx.write(plan.path(&lib.target), rewritten);
    lib.reference
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_before_the_file_name_are_skipped() {
        for (args, want) in [
            (" tex.png", Some("tex.png")),
            (" -s 1 1 1 tex.png", Some("tex.png")),
            (" -s 2 tex.png", Some("tex.png")),
            (
                " -o 0.5 0.5 -clamp on -bm 0.3 sub/t x.png  ",
                Some("sub/t x.png"),
            ),
            (
                "\t-blendu off -mm 0 1 -type sphere env.png",
                Some("env.png"),
            ),
            (" -imfchan r -texres 512 height.tga", Some("height.tga")),
            // the last word is always the file, even where it could be an option's number
            (" -s 1 1 1", Some("1")),
            ("", None),
        ] {
            assert_eq!(file_name(args), want, "{args:?}");
        }
    }

    const LIB: &[u8] = b"# lib\r\nnewmtl a\r\nKd 1 0 0\r\nmap_Kd -s 1 1 1 ../tex/a.png\r\n\
        bump -bm 0.5 ../tex/n.png\r\nnewmtl b\nmap_d  ../tex/a.png  \nrefl -type cube_top up.png\n\
        refl -type cube_bottom down.png\ndisp d.png\ndecal -clamp on dec.png\nmap_ka \xff.png\n";

    #[test]
    fn tobj_and_the_lines_find_every_texture_once() {
        let (names, status) = textures(LIB);
        assert_eq!(status, Ok(()));
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(
            sorted,
            [
                "../tex/a.png",
                "../tex/n.png",
                "d.png",
                "dec.png",
                "down.png",
                "up.png",
                "\u{fffd}.png"
            ]
        );
    }

    #[test]
    fn rewrite_changes_only_the_renamed_file_names() {
        let renamed: HashMap<String, String> = [
            ("../tex/a.png".to_owned(), "a.png".to_owned()),
            ("up.png".to_owned(), "up_1.png".to_owned()),
        ]
        .into();
        let out = rewrite(LIB, &renamed);
        let want = LIB.to_vec().iter().map(|&b| b as char).collect::<String>();
        let want = want
            .replace("-s 1 1 1 ../tex/a.png", "-s 1 1 1 a.png")
            .replace("map_d  ../tex/a.png  ", "map_d  a.png  ")
            .replace("cube_top up.png", "cube_top up_1.png");
        let want: Vec<u8> = want.chars().map(|c| c as u8).collect();
        assert_eq!(out, want);
        assert_eq!(rewrite(LIB, &HashMap::new()), LIB, "no renames, no change");
    }

    /// Beside its source, a library whose textures lie outside the folder gets a copy of its
    /// own under a new name; the source library is not touched.
    #[test]
    fn a_library_rewritten_beside_its_source_gets_a_new_name() {
        let dir = std::env::temp_dir().join(format!("ks-mtl-beside-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("m")).unwrap();
        std::fs::create_dir_all(dir.join("tex")).unwrap();
        let lib = b"newmtl a\nmap_Kd -s 2 2 ../tex/t.png\nmap_Ks s.png\n";
        std::fs::write(dir.join("m/lib.mtl"), lib).unwrap();
        std::fs::write(dir.join("m/s.png"), b"s").unwrap();
        std::fs::write(dir.join("tex/t.png"), b"t").unwrap();
        let from = dir.join("m");
        let mut plan = Companions::new(&from.join("out.obj"));
        let mut tx = Transaction::new(&from, false);
        let here = Referrer {
            source_dir: &from,
            target_dir: Path::new(""),
        };
        let new = place_library(&mut plan, &mut tx, here, "lib.mtl", "car.obj");
        assert_eq!(new.as_deref(), Some("lib_1.mtl"));
        tx.commit().unwrap();
        assert_eq!(std::fs::read(from.join("lib.mtl")).unwrap(), lib);
        assert_eq!(
            std::fs::read(from.join("lib_1.mtl")).unwrap(),
            b"newmtl a\nmap_Kd -s 2 2 t.png\nmap_Ks s.png\n"
        );
        assert_eq!(std::fs::read(from.join("t.png")).unwrap(), b"t");
        assert!(plan.into_warnings().is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
