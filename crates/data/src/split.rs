//! Split lists: one sample per line, `<rgb_relpath> <depth_relpath>`, both relative to the data
//! path (UniFuse `datasets/*.py`, `__getitem__`). Blank lines and `#` comments are skipped, as
//! `numpy.loadtxt` (which the reference reads them with) does; any other line must have exactly two
//! fields.

use std::path::{Path, PathBuf};

use crate::DataError;

/// One sample line of a split list.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SplitEntry {
    /// 1-based line number in the list.
    pub line: usize,
    /// RGB path relative to the data path, as written.
    pub rgb: String,
    /// Depth path relative to the data path, as written.
    pub depth: String,
}

/// Parse the text of a split list read from `path` (named in errors): one result per sample line,
/// so that `pano data check` can report every malformed line, not only the first.
pub fn parse_split(text: &str, path: &Path) -> Vec<Result<SplitEntry, DataError>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            let t = l.trim();
            !t.is_empty() && !t.starts_with('#')
        })
        .map(|(i, l)| {
            let fields: Vec<&str> = l.split_whitespace().collect();
            match fields[..] {
                [rgb, depth] => Ok(SplitEntry {
                    line: i + 1,
                    rgb: rgb.to_string(),
                    depth: depth.to_string(),
                }),
                _ => Err(DataError::SplitLine {
                    path: path.to_path_buf(),
                    line: i + 1,
                    text: l.to_string(),
                    message: format!(
                        "expected two paths `<rgb> <depth>`, found {} field(s)",
                        fields.len()
                    ),
                }),
            }
        })
        .collect()
}

/// Check that a split-list path stays inside the data folder it is joined to: relative, with no
/// `..` (an absolute path or `..` would read, or through `pano data synthesize` write, outside
/// `--data-path`). Errors are messages for [`DataError::SplitLine`].
pub fn confined(rel: &str) -> Result<(), String> {
    use std::path::Component;
    let inside = Path::new(rel)
        .components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    if inside {
        Ok(())
    } else {
        Err(format!(
            "{rel:?} leaves the data folder: paths must be relative to it, without `..`"
        ))
    }
}

/// Read a split list; the first malformed line is an error naming the list and the line.
pub fn read_split(path: &Path) -> Result<Vec<SplitEntry>, DataError> {
    let text = std::fs::read_to_string(path).map_err(|cause| DataError::Io {
        path: path.to_path_buf(),
        cause,
    })?;
    parse_split(&text, path).into_iter().collect()
}

/// 3D60's `recover_filename` (UniFuse `datasets/threeD60.py`, which splits on the first `.` of the
/// path) on a relative path: the token after the last `_`
/// before the first `.` is the rotation in degrees, and the file actually read is the
/// un-rotated render, the same name with that token replaced by `0`:
/// `…_Left_Down_90.0.png` → (`…_Left_Down_0.0.png`, 90).
///
/// The reference applies this to the full path, so a `.` in `--data_path` breaks it; here it
/// only ever sees the relative name. Errors are messages for [`DataError::SplitLine`].
pub fn recover_3d60(rel: &str) -> Result<(String, u32), String> {
    let pieces: Vec<&str> = rel.split('.').collect();
    if pieces.len() < 3 {
        return Err("3D60 names end in `_<rotation>.0.<ext>`".into());
    }
    let first = pieces[0];
    let token = first.rsplit('_').next().unwrap_or("");
    let rot: u32 = token
        .parse()
        .map_err(|_| format!("3D60 rotation {token:?} is not a whole number of degrees"))?;
    let stem = &first[..first.len() - token.len()];
    let n = pieces.len();
    Ok((format!("{stem}0.{}.{}", pieces[n - 2], pieces[n - 1]), rot))
}

/// A split entry resolved to files: the paths to read and the rotation (degrees) to apply.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ResolvedEntry {
    /// 1-based line in the list.
    pub line: usize,
    /// RGB file to read.
    pub rgb: PathBuf,
    /// Depth file to read.
    pub depth: PathBuf,
    /// Yaw rotation in degrees applied after reading (3D60's listed rotation; 0 elsewhere).
    pub rotation: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use pano_testkit::temp_dir;

    #[test]
    fn lines_parse_and_malformed_lines_name_file_and_line() {
        let text = "a/rgb.png a/d.png\n\n# comment\nb/rgb.png   b/d.png\r\nonly_one.png\nx y z\n";
        let path = Path::new("/lists/train.txt");
        let got = parse_split(text, path);
        assert_eq!(got.len(), 4);
        let e = got[1].as_ref().unwrap();
        assert_eq!(
            (e.line, e.rgb.as_str(), e.depth.as_str()),
            (4, "b/rgb.png", "b/d.png")
        );
        let err = got[2].as_ref().unwrap_err().to_string();
        assert!(
            err.contains("/lists/train.txt line 5") && err.contains("1 field"),
            "{err}"
        );
        let err = got[3].as_ref().unwrap_err().to_string();
        assert!(err.contains("line 6") && err.contains("3 field"), "{err}");
    }

    #[test]
    fn read_split_stops_at_the_first_bad_line() {
        let dir_tmp = temp_dir("split");
        let dir = dir_tmp.path().to_path_buf();
        let path = dir.join("s.txt");
        std::fs::write(&path, "a b\nc\n").unwrap();
        let err = read_split(&path).unwrap_err();
        assert!(matches!(err, DataError::SplitLine { line: 2, .. }), "{err}");
        let missing = read_split(&dir.join("none.txt")).unwrap_err();
        assert!(missing.is_missing_file() && missing.to_string().contains("none.txt"));
    }

    /// All four angles of the 3D60 lists, rebuilt to the un-rotated `0.0` render.
    #[test]
    fn recover_3d60_all_four_angles() {
        let base = "Matterport3D/86_fa5f_color_0_Left_Down_";
        for rot in [0u32, 90, 180, 270] {
            let (name, r) = recover_3d60(&format!("{base}{rot}.0.png")).unwrap();
            assert_eq!(
                (name.as_str(), r),
                ("Matterport3D/86_fa5f_color_0_Left_Down_0.0.png", rot)
            );
            let (name, r) =
                recover_3d60(&format!("SunCG/x_depth_0_Left_Down_{rot}.0.exr")).unwrap();
            assert_eq!(
                (name.as_str(), r),
                ("SunCG/x_depth_0_Left_Down_0.0.exr", rot)
            );
        }
        assert!(recover_3d60("a_b.png").is_err());
        assert!(
            recover_3d60("a_left.0.png")
                .unwrap_err()
                .contains("\"left\"")
        );
    }
}
