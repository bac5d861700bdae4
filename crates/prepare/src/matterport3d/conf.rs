//! Matterport3D's `undistorted_camera_parameters/<scan>.conf` (niessner/Matterport
//! `data_organization.md`): a header, then blocks of one `intrinsics_matrix` line and six `scan`
//! lines, each scan line naming a depth and a colour view and giving its camera-to-world pose.
//!
//! The reference (`UniFuse/Matterport3D/parse_para_file.m`) takes panorama `i` to be scan lines
//! `18i … 18i+17` without looking; here the order is checked: the 18 lines of a panorama share
//! one uuid, come as three blocks of six (cameras 0, 1, 2), and name yaws 0..5 in order.

use std::path::{Path, PathBuf};

use crate::PrepareError;

/// Pinhole intrinsics of one camera block (pixels; `cx`, `cy` 0-based as in OpenCV).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

/// One `scan` line: a view of a panorama and its pose.
#[derive(Clone, Debug, PartialEq)]
pub struct View {
    /// 1-based line number in the `.conf`.
    pub line: usize,
    /// Depth file name, `<uuid>_d<cam>_<yaw>.png`.
    pub depth_file: String,
    /// Colour file name, `<uuid>_i<cam>_<yaw>.jpg`.
    pub color_file: String,
    /// Intrinsics of its block.
    pub intrinsics: Intrinsics,
    /// Row-major 4×4 camera-to-world pose (camera x right, y up, looking along −z; metres).
    pub pose: [[f64; 4]; 4],
}

/// The 18 views of one tripod spot, in the reference's order (camera-major, yaw-minor).
#[derive(Clone, Debug, PartialEq)]
pub struct Panorama {
    /// The uuid: the output name.
    pub uuid: String,
    /// Views `_0_0 … _0_5, _1_0 … _2_5`.
    pub views: Vec<View>,
}

/// A parsed `.conf`: its path and its panoramas, each already checked or failed.
#[derive(Debug)]
pub struct Conf {
    /// The file.
    pub path: PathBuf,
    /// Per panorama (in file order), its views or what is wrong with them. The uuid is known
    /// for failures too (from the first line of the group).
    pub panoramas: Vec<(String, Result<Panorama, PrepareError>)>,
}

fn conf_error(path: &Path, line: usize, message: impl Into<String>) -> PrepareError {
    PrepareError::Conf {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

fn numbers<const N: usize>(
    path: &Path,
    line: usize,
    fields: &[&str],
    what: &str,
) -> Result<[f64; N], PrepareError> {
    if fields.len() != N {
        return Err(conf_error(
            path,
            line,
            format!("{what}: expected {N} numbers, found {}", fields.len()),
        ));
    }
    let mut out = [0.0; N];
    for (o, f) in out.iter_mut().zip(fields) {
        *o = f
            .parse()
            .map_err(|_| conf_error(path, line, format!("{what}: {f:?} is not a number")))?;
    }
    Ok(out)
}

/// `(uuid, kind, camera, yaw)` of `<uuid>_<kind><cam>_<yaw>.<ext>`, e.g. `("ab…", 'd', 1, 3)`.
fn view_name(name: &str) -> Option<(&str, char, usize, usize)> {
    let stem = name.rsplit_once('.')?.0;
    let (uuid, rest) = stem.split_once('_')?;
    let (cam, yaw) = rest.split_once('_')?;
    let mut chars = cam.chars();
    let kind = chars.next()?;
    Some((uuid, kind, chars.as_str().parse().ok()?, yaw.parse().ok()?))
}

/// A scan line as read, before grouping.
struct Line {
    view: View,
    uuid: String,
    /// Index of its intrinsics block, and its position in the block.
    block: usize,
    in_block: usize,
}

/// Parse `text`, the contents of the `.conf` at `path`. A line that cannot be read at all (a
/// `scan` line without 16 numbers, a number that is not one, a scan line before any intrinsics,
/// an `n_images` that disagrees with the scan lines) fails the whole file; a panorama whose lines
/// are out of order fails only that panorama.
pub fn parse(path: &Path, text: &str) -> Result<Conf, PrepareError> {
    let mut n_images = None;
    let mut intrinsics: Option<(Intrinsics, usize)> = None;
    let mut blocks = 0;
    let mut lines: Vec<Line> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let fields: Vec<&str> = raw.split_whitespace().collect();
        match fields.first().copied() {
            None => {}
            Some("n_images") => {
                let [n] = numbers::<1>(path, line, &fields[1..], "n_images")?;
                n_images = Some((n as usize, line));
            }
            Some("dataset" | "depth_directory" | "color_directory") => {}
            Some("intrinsics_matrix") => {
                intrinsics = Some((intrinsics_line(path, line, &fields)?, 0));
                blocks += 1;
            }
            Some("scan") => {
                let Some((k, in_block)) = intrinsics.as_mut() else {
                    return Err(conf_error(
                        path,
                        line,
                        "a scan line before any intrinsics_matrix line",
                    ));
                };
                lines.push(scan_line(path, line, &fields, *k, (blocks, *in_block))?);
                *in_block += 1;
            }
            Some(other) => {
                return Err(conf_error(
                    path,
                    line,
                    format!("unknown line kind {other:?} (expected intrinsics_matrix or scan)"),
                ));
            }
        }
    }
    if let Some((n, line)) = n_images
        && n != lines.len()
    {
        return Err(conf_error(
            path,
            line,
            format!(
                "n_images says {n}, but the file has {} scan lines",
                lines.len()
            ),
        ));
    }
    Ok(Conf {
        path: path.to_path_buf(),
        panoramas: panoramas(path, &lines),
    })
}

/// The intrinsics of an `intrinsics_matrix` line (`fields`, the line's words), checked.
fn intrinsics_line(path: &Path, line: usize, fields: &[&str]) -> Result<Intrinsics, PrepareError> {
    let m = numbers::<9>(path, line, &fields[1..], "intrinsics_matrix")?;
    let k = Intrinsics {
        fx: m[0],
        cx: m[2],
        fy: m[4],
        cy: m[5],
    };
    if !(k.fx > 0.0 && k.fy > 0.0) {
        return Err(conf_error(
            path,
            line,
            format!("focal lengths must be positive, got {} and {}", k.fx, k.fy),
        ));
    }
    Ok(k)
}

/// A `scan` line (`fields`, the line's words) with the intrinsics `k` of its block, and where
/// it stands: (intrinsics block, index in the block).
fn scan_line(
    path: &Path,
    line: usize,
    fields: &[&str],
    k: Intrinsics,
    (block, in_block): (usize, usize),
) -> Result<Line, PrepareError> {
    if fields.len() < 3 {
        return Err(conf_error(
            path,
            line,
            "expected `scan <depth file> <colour file> <16 numbers>`",
        ));
    }
    let m = numbers::<16>(path, line, &fields[3..], "pose")?;
    let pose = std::array::from_fn(|r| std::array::from_fn(|c| m[4 * r + c]));
    let uuid = view_name(fields[1]).map_or(fields[1], |v| v.0).to_string();
    Ok(Line {
        view: View {
            line,
            depth_file: fields[1].to_string(),
            color_file: fields[2].to_string(),
            intrinsics: k,
            pose,
        },
        uuid,
        block,
        in_block,
    })
}

/// Consecutive lines of one uuid grouped into panoramas, each group's order checked.
fn panoramas(path: &Path, lines: &[Line]) -> Vec<(String, Result<Panorama, PrepareError>)> {
    let mut panoramas = Vec::new();
    let mut start = 0;
    while start < lines.len() {
        let uuid = lines[start].uuid.clone();
        let end = (start..lines.len())
            .find(|&i| lines[i].uuid != uuid)
            .unwrap_or(lines.len());
        let group = &lines[start..end];
        panoramas.push((uuid.clone(), check_group(path, &uuid, group)));
        start = end;
    }
    panoramas
}

/// The 18 lines of one uuid as a [`Panorama`], or the first line that breaks the order.
fn check_group(path: &Path, uuid: &str, group: &[Line]) -> Result<Panorama, PrepareError> {
    if group.len() != 18 {
        return Err(conf_error(
            path,
            group[0].view.line,
            format!(
                "panorama {uuid} has {} scan lines from here, expected 18 (3 cameras × 6 yaws)",
                group.len()
            ),
        ));
    }
    for (k, l) in group.iter().enumerate() {
        let (cam, yaw) = (k / 6, k % 6);
        let want_depth = format!("{uuid}_d{cam}_{yaw}.png");
        let want_color = format!("{uuid}_i{cam}_{yaw}.jpg");
        if l.view.depth_file != want_depth || l.view.color_file != want_color {
            return Err(conf_error(
                path,
                l.view.line,
                format!(
                    "expected view {cam}_{yaw} of panorama {uuid} ({want_depth} {want_color}), \
                     found {} {}",
                    l.view.depth_file, l.view.color_file
                ),
            ));
        }
        let block_start = &group[k - yaw];
        if l.in_block != yaw || l.block != block_start.block {
            return Err(conf_error(
                path,
                l.view.line,
                format!(
                    "view {cam}_{yaw} of panorama {uuid} should be scan line {} of the \
                     intrinsics block of camera {cam} (3 blocks of 6 per panorama)",
                    yaw + 1
                ),
            ));
        }
    }
    Ok(Panorama {
        uuid: uuid.to_string(),
        views: group.iter().map(|l| l.view.clone()).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape of the real excerpt in niessner/Matterport issue #66 (scan with 2358 images;
    /// its first two lines, values as printed there), completed to one panorama of 18 lines.
    fn excerpt(n_images: usize) -> String {
        let uuid = "03a8325e3b054e3fad7e1e7091f9d283";
        let mut s = format!(
            "dataset matterport\nn_images {n_images}\ndepth_directory undistorted_depth_images\n\
             color_directory undistorted_color_images\n\n"
        );
        let poses = [
            "0.90525 0.275848 0.323155 -2.99825 0.42464 -0.612795 -0.666455 -14.4532 \
             0.0141878 0.740533 -0.67187 1.33124 0 0 0 1",
            "0.820534 -0.381542 -0.425615 -2.98374 -0.571596 -0.547236 -0.6114 -14.4543 \
             0.000362848 0.744955 -0.667115 1.33115 0 0 0 1",
        ];
        for cam in 0..3 {
            s += "intrinsics_matrix 1076.45 0 631.116  0 1077.19 509.202  0 0 1\n";
            for yaw in 0..6 {
                s += &format!(
                    "scan {uuid}_d{cam}_{yaw}.png {uuid}_i{cam}_{yaw}.jpg {}\n",
                    poses[yaw % 2]
                );
            }
            s += "\n";
        }
        s
    }

    #[test]
    fn parses_the_real_excerpt() {
        let conf = parse(Path::new("x.conf"), &excerpt(18)).unwrap();
        assert_eq!(conf.panoramas.len(), 1);
        let p = conf.panoramas[0].1.as_ref().unwrap();
        assert_eq!(p.uuid, "03a8325e3b054e3fad7e1e7091f9d283");
        assert_eq!(p.views.len(), 18);
        let v = &p.views[0];
        assert_eq!(v.line, 7);
        assert_eq!(v.depth_file, "03a8325e3b054e3fad7e1e7091f9d283_d0_0.png");
        assert_eq!(
            v.intrinsics,
            Intrinsics {
                fx: 1076.45,
                fy: 1077.19,
                cx: 631.116,
                cy: 509.202
            }
        );
        assert_eq!(v.pose[0], [0.90525, 0.275848, 0.323155, -2.99825]);
        assert_eq!(v.pose[2][3], 1.33124);
        assert_eq!(v.pose[3], [0.0, 0.0, 0.0, 1.0]);
        // Camera 1, yaw 0 is the 7th view: line 5 header + (intrinsics + 6 scans + blank) + 2.
        assert_eq!(p.views[6].line, 15);
        assert_eq!(
            p.views[6].depth_file,
            "03a8325e3b054e3fad7e1e7091f9d283_d1_0.png"
        );
        assert_eq!(p.views[7].pose[1][0], -0.571596);
    }

    #[test]
    fn order_errors_name_the_line_and_fail_only_their_panorama() {
        let good = excerpt(36);
        let other = good.replace("03a8325e3b054e3fad7e1e7091f9d283", "ffff");
        // Swap views 1_1 and 1_2 of the second panorama.
        let body = other.split_once("\n\n").unwrap().1;
        let swapped = body
            .replace("ffff_d1_1.png ffff_i1_1.jpg", "@@")
            .replace("ffff_d1_2.png ffff_i1_2.jpg", "ffff_d1_1.png ffff_i1_1.jpg")
            .replace("@@", "ffff_d1_2.png ffff_i1_2.jpg");
        let text = format!("{good}{swapped}");
        let conf = parse(Path::new("s.conf"), &text).unwrap();
        assert_eq!(conf.panoramas.len(), 2);
        assert!(conf.panoramas[0].1.is_ok());
        let (uuid, res) = &conf.panoramas[1];
        assert_eq!(uuid, "ffff");
        let err = res.as_ref().unwrap_err().to_string();
        // 29 lines of the first panorama, then intrinsics, 6 scans, blank, intrinsics, 1_0 and
        // (line 40) 1_2 where 1_1 belongs.
        assert!(
            err.starts_with("s.conf line 40: expected view 1_1 of panorama ffff"),
            "{err}"
        );
    }

    #[test]
    fn a_block_of_five_is_an_error() {
        let text = excerpt(18).replacen(
            "scan 03a8325e3b054e3fad7e1e7091f9d283_d0_5.png 03a8325e3b054e3fad7e1e7091f9d283_i0_5.jpg",
            "intrinsics_matrix 1076.45 0 631.116  0 1077.19 509.202  0 0 1\nscan \
             03a8325e3b054e3fad7e1e7091f9d283_d0_5.png 03a8325e3b054e3fad7e1e7091f9d283_i0_5.jpg",
            1,
        );
        // The extra intrinsics line (12) splits camera 0's block after five views: view 0_5
        // (line 13) opens a block instead of ending one.
        let conf = parse(Path::new("s.conf"), &text).unwrap();
        let err = conf.panoramas[0].1.as_ref().unwrap_err().to_string();
        assert!(
            err.contains("line 13:") && err.contains("3 blocks of 6"),
            "{err}"
        );
    }

    #[test]
    fn unreadable_lines_fail_the_file() {
        let p = Path::new("s.conf");
        let bad_number = excerpt(18).replacen("0.275848", "0.27x", 1);
        let err = parse(p, &bad_number).unwrap_err().to_string();
        assert_eq!(err, "s.conf line 7: pose: \"0.27x\" is not a number");
        let short = excerpt(18).replacen(" 0 0 0 1\n", " 0 0 0\n", 1);
        let err = parse(p, &short).unwrap_err().to_string();
        assert_eq!(err, "s.conf line 7: pose: expected 16 numbers, found 15");
        let err = parse(p, &excerpt(19)).unwrap_err().to_string();
        assert_eq!(
            err,
            "s.conf line 2: n_images says 19, but the file has 18 scan lines"
        );
    }

    #[test]
    fn view_names_split_into_parts() {
        assert_eq!(view_name("abc_d1_5.png"), Some(("abc", 'd', 1, 5)));
        assert_eq!(view_name("abc_i0_0.jpg"), Some(("abc", 'i', 0, 0)));
        assert_eq!(view_name("abc.png"), None);
    }
}
