//! What `sweep` and `atlas` share as batches of closed-loop runs: the shard
//! of the runs a process does (`--shard K/N` or the Slurm job array's task),
//! the thread pool and the progress bar, the metadata and the JSON file of a
//! shard, the CSV table, and the rule by which shards merge (sorted by run
//! index, the first row of an index kept).

use crate::CmdError;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// A shard `K/N`: the K-th (1-based) of N slices of the runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

/// Parse `K/N` (1-based); clap names the flag and the value around the message.
pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| "expected K/N, e.g. 1/4".to_string())?;
    let k: usize = k.trim().parse().map_err(|_| format!("bad K `{k}`"))?;
    let n: usize = n.trim().parse().map_err(|_| format!("bad N `{n}`"))?;
    if n == 0 || k == 0 || k > n {
        return Err(format!("need 1 <= K <= N, got {k}/{n}"));
    }
    Ok(Shard { k, n })
}

/// The shard of a Slurm job array task, from `SLURM_ARRAY_TASK_ID`,
/// `_COUNT`, `_MIN` (default 0) and `_STEP` (default 1), as read by `get`;
/// `None` outside an array job.
pub fn shard_from_env(get: impl Fn(&str) -> Option<String>) -> Result<Option<Shard>, String> {
    let Some(id) = get("SLURM_ARRAY_TASK_ID") else {
        return Ok(None);
    };
    let num = |name: &str, default: Option<usize>| -> Result<usize, String> {
        match get(name) {
            Some(v) => v
                .trim()
                .parse()
                .map_err(|_| format!("{name}=`{v}` is not a whole number")),
            None => default.ok_or_else(|| format!("SLURM_ARRAY_TASK_ID is set but {name} is not")),
        }
    };
    let id: usize = id
        .trim()
        .parse()
        .map_err(|_| format!("SLURM_ARRAY_TASK_ID=`{id}` is not a whole number"))?;
    let n = num("SLURM_ARRAY_TASK_COUNT", None)?;
    let min = num("SLURM_ARRAY_TASK_MIN", Some(0))?;
    let step = num("SLURM_ARRAY_TASK_STEP", Some(1))?.max(1);
    if id < min || !(id - min).is_multiple_of(step) || (id - min) / step >= n {
        return Err(format!(
            "SLURM_ARRAY_TASK_ID={id} is not one of the {n} tasks from {min} in steps of {step}"
        ));
    }
    let k = (id - min) / step + 1;
    Ok(Some(Shard { k, n }))
}

/// `--shard` when given, else the Slurm job array's task (see [`shard_from_env`]).
pub fn effective_shard(flag: Option<Shard>) -> Result<Option<Shard>, CmdError> {
    if flag.is_some() {
        return Ok(flag);
    }
    let s = shard_from_env(|k| std::env::var(k).ok()).map_err(CmdError::usage)?;
    if let Some(s) = s {
        eprintln!("shard {s} from the Slurm job array (SLURM_ARRAY_TASK_ID)");
    }
    Ok(s)
}

/// The worker threads of `--threads` (`None`: all cores).
pub fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool, CmdError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| CmdError::failed(format!("thread pool: {e}")))
}

/// The progress bar over `n` runs (hidden when `quiet`).
pub fn progress(n: usize, quiet: bool) -> indicatif::ProgressBar {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(n as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "[{bar:40}] {pos}/{len} runs ({elapsed}, eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("#>-"),
    );
    bar
}

/// The metadata of this process (run.json's `meta`) as JSON; `null` if it
/// cannot be written as JSON.
pub fn meta() -> serde_json::Value {
    serde_json::to_value(crate::output::RunMeta::collect(0.0)).unwrap_or_default()
}

/// Write `value` to `path` as pretty JSON with a final line end.
pub fn write_json(path: &Path, value: &impl Serialize) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)? + "\n";
    std::fs::write(path, text)
}

/// A shard's JSON file `path`; `what` names the file's kind in the error
/// ("an atlas.json").
pub fn read_json<T: DeserializeOwned>(path: &Path, what: &str) -> Result<T, CmdError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CmdError::usage(format!("cannot read {}: {e}", path.display())))?;
    parse_json(path, &text, what)
}

/// The text of the JSON file `path` as a `T`; a usage error naming the file
/// and `what` it should have been otherwise.
pub fn parse_json<T: DeserializeOwned>(path: &Path, text: &str, what: &str) -> Result<T, CmdError> {
    serde_json::from_str(text)
        .map_err(|e| CmdError::usage(format!("{}: not {what}: {e}", path.display())))
}

/// Write a CSV table (header, then the rows' cells) to `w` and flush it.
pub fn write_csv<W, H, R>(w: W, header: H, rows: impl IntoIterator<Item = R>) -> csv::Result<()>
where
    W: std::io::Write,
    H: IntoIterator,
    H::Item: AsRef<[u8]>,
    R: IntoIterator,
    R::Item: AsRef<[u8]>,
{
    let mut c = crate::output::csv_writer(w);
    c.write_record(header)?;
    for r in rows {
        c.write_record(r)?;
    }
    c.flush()?;
    Ok(())
}

/// Rows of several shards (or appended more than once) as one table: sorted
/// by run index, the first row of each index kept.
pub fn by_index<R>(rows: &mut Vec<R>, index: impl Fn(&R) -> usize) {
    rows.sort_by_key(&index);
    rows.dedup_by_key(|r| index(r));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_array_tasks_map_onto_shards_one_each() {
        let env = |vars: &[(&str, &str)]| {
            let v: Vec<(String, String)> = vars
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect();
            move |k: &str| v.iter().find(|(a, _)| a == k).map(|(_, b)| b.clone())
        };
        assert_eq!(shard_from_env(env(&[])), Ok(None));
        // --array=0-3: ids 0..3 are shards 1/4..4/4
        for id in 0..4 {
            let ids = id.to_string();
            let got = shard_from_env(env(&[
                ("SLURM_ARRAY_TASK_ID", &ids),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ]));
            assert_eq!(got, Ok(Some(Shard { k: id + 1, n: 4 })));
        }
        // --array=1-7:2 (1, 3, 5, 7)
        let got = shard_from_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
        ]));
        assert_eq!(got, Ok(Some(Shard { k: 3, n: 4 })));
        for bad in [
            vec![("SLURM_ARRAY_TASK_ID", "2")],
            vec![
                ("SLURM_ARRAY_TASK_ID", "x"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ],
            vec![
                ("SLURM_ARRAY_TASK_ID", "4"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
            ],
        ] {
            let e = shard_from_env(env(&bad)).unwrap_err();
            assert!(e.contains("SLURM_ARRAY_TASK"), "{e}");
        }
    }

    #[test]
    fn merged_rows_are_sorted_by_index_and_the_first_of_an_index_wins() {
        let mut rows = vec![(3, "a"), (1, "b"), (3, "c"), (2, "d"), (1, "e")];
        by_index(&mut rows, |r| r.0);
        assert_eq!(rows, [(1, "b"), (2, "d"), (3, "a")]);
    }
}
