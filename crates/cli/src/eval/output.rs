//! The report folder of one `gpomcp eval` run: `command.txt` (the argv),
//! `table.md` (everything the run printed to stdout) and `<name>.json` (its
//! numbers). `--out DIR` names the folder; without it the folder is
//! `reports/eval/<subcommand>-<UTC YYYYMMDD-HHMMSS>/`.

use std::cell::RefCell;
use std::path::{Path, PathBuf};

use anyhow::Context;

/// The shared `--out` flag.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct OutArgs {
    /// Report folder (default `reports/eval/<subcommand>-<UTC YYYYMMDD-HHMMSS>/`):
    /// command.txt, table.md and a JSON of the numbers.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Prints lines to stdout and keeps them for `table.md`.
pub struct Report {
    dir: PathBuf,
    name: String,
    text: RefCell<String>,
}

impl Report {
    /// Creates the folder (dated unless `out` is given) and writes `command.txt`.
    pub fn create(subcommand: &str, out: &OutArgs) -> anyhow::Result<Self> {
        let dir = match &out.out {
            Some(d) => {
                std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
                d.clone()
            }
            None => dated_folder(Path::new("reports/eval"), subcommand)?,
        };
        let argv: Vec<String> = std::env::args().map(|a| shell_quote(&a)).collect();
        crate::atomic::write(&dir.join("command.txt"), (argv.join(" ") + "\n").as_bytes())?;
        Ok(Self {
            dir,
            name: subcommand.replace('-', "_"),
            text: RefCell::new(String::new()),
        })
    }

    /// Prints one line (or several, joined by newlines) and keeps it.
    pub fn line(&self, s: impl AsRef<str>) {
        let s = s.as_ref();
        println!("{s}");
        let mut t = self.text.borrow_mut();
        t.push_str(s);
        t.push('\n');
    }

    /// Prints and keeps each of `lines`.
    pub fn lines<S: AsRef<str>>(&self, lines: impl IntoIterator<Item = S>) {
        for l in lines {
            self.line(l);
        }
    }

    /// Writes `table.md` and `<name>.json`, and names the folder on stderr.
    pub fn finish(self, numbers: &serde_json::Value) -> anyhow::Result<PathBuf> {
        crate::atomic::write(&self.dir.join("table.md"), self.text.borrow().as_bytes())?;
        let json = self.dir.join(format!("{}.json", self.name));
        crate::atomic::write(&json, serde_json::to_string_pretty(numbers)?.as_bytes())?;
        eprintln!("report folder: {}", self.dir.display());
        Ok(self.dir)
    }
}

/// `root/<name>-<UTC YYYYMMDD-HHMMSS>`, with `-2`, `-3`, ... when taken.
fn dated_folder(root: &Path, name: &str) -> anyhow::Result<PathBuf> {
    std::fs::create_dir_all(root).with_context(|| format!("creating {}", root.display()))?;
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let stem = format!("{name}-{}", utc_stamp(secs));
    for k in 1..1000 {
        let dir = if k == 1 {
            root.join(&stem)
        } else {
            root.join(format!("{stem}-{k}"))
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e).with_context(|| format!("creating {}", dir.display())),
        }
    }
    anyhow::bail!("no free report folder for {}", root.join(stem).display())
}

/// Seconds since the Unix epoch as `YYYYMMDD-HHMMSS` (UTC, proleptic Gregorian).
pub fn utc_stamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // days since 1970-01-01 -> civil date (H. Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// An argument as a shell would need it written.
fn shell_quote(a: &str) -> String {
    if !a.is_empty()
        && a.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./,=:+@%".contains(c))
    {
        a.to_string()
    } else {
        format!("'{}'", a.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps() {
        assert_eq!(utc_stamp(0), "19700101-000000");
        assert_eq!(utc_stamp(951_782_400), "20000229-000000");
        assert_eq!(utc_stamp(1_766_059_199), "20251218-115959");
    }

    #[test]
    fn quoting() {
        assert_eq!(shell_quote("--scenes"), "--scenes");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote(""), "''");
    }
}
