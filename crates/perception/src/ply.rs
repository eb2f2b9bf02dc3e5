//! ASCII PLY dump of a cloud, to inspect a frame's stages in a viewer.

use std::io::Write;
use std::path::Path;

use nalgebra::Point3;

use crate::PerceptionError;

/// Writes `points` (with `colors` when given, same length) as ASCII PLY.
pub fn write_ply(
    path: &Path,
    points: &[Point3<f32>],
    colors: Option<&[[u8; 3]]>,
) -> Result<(), PerceptionError> {
    if let Some(c) = colors
        && c.len() != points.len()
    {
        return Err(PerceptionError::InvalidConfig(format!(
            "{} colours for {} points",
            c.len(),
            points.len()
        )));
    }
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    write_ply_to(&mut w, points, colors)?;
    w.flush()?;
    Ok(())
}

/// [`write_ply`] into any writer.
pub fn write_ply_to(
    w: &mut impl Write,
    points: &[Point3<f32>],
    colors: Option<&[[u8; 3]]>,
) -> Result<(), PerceptionError> {
    writeln!(w, "ply\nformat ascii 1.0\nelement vertex {}", points.len())?;
    writeln!(w, "property float x\nproperty float y\nproperty float z")?;
    if colors.is_some() {
        writeln!(
            w,
            "property uchar red\nproperty uchar green\nproperty uchar blue"
        )?;
    }
    writeln!(w, "end_header")?;
    for (i, p) in points.iter().enumerate() {
        match colors {
            Some(c) => writeln!(
                w,
                "{} {} {} {} {} {}",
                p.x, p.y, p.z, c[i][0], c[i][1], c[i][2]
            )?,
            None => writeln!(w, "{} {} {}", p.x, p.y, p.z)?,
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_rows() {
        let mut buf = Vec::new();
        write_ply_to(&mut buf, &[Point3::new(1.0, 2.0, 3.5)], Some(&[[1, 2, 3]])).unwrap();
        let s = String::from_utf8(buf).unwrap();
        assert!(s.contains("element vertex 1\n"));
        assert!(s.ends_with("end_header\n1 2 3.5 1 2 3\n"));
        assert!(write_ply(Path::new("/nonexistent-dir/x.ply"), &[], None).is_err());
    }
}
