//! `--shard K/N` and `--shard auto[/N]`: which deterministic slice of a sweep's runs (or
//! a dataset's samples) this process takes.
//!
//! `auto` reads the slice from the job scheduler's environment, so that an array script
//! needs no arithmetic:
//! - Slurm job arrays: K = `SLURM_ARRAY_TASK_ID`. N is the array's task count
//!   (`SLURM_ARRAY_TASK_COUNT`), taken only when the array is exactly `0..N-1`
//!   (`SLURM_ARRAY_TASK_MIN` = 0, `SLURM_ARRAY_TASK_MAX` = N − 1, no step). A
//!   resubmission of some indices (`--array=3,7`) or an array with a step is not, and
//!   then the count must be given.
//! - Kubernetes Indexed Jobs: K = `JOB_COMPLETION_INDEX`; the count must be given (the
//!   pod's environment does not hold `completions`).
//!
//! The count is given as `--shard auto/N` or in `HARVEST_TWIN_SHARD_COUNT`; the flag
//! wins over the variable, and both win over the array's own count.

use anyhow::{Result, bail};

/// The environment variable that gives `--shard auto` its shard count.
pub const SHARD_COUNT_VAR: &str = "HARVEST_TWIN_SHARD_COUNT";

/// A parsed `--shard` value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardArg {
    /// `K/N`.
    Fixed(usize, usize),
    /// `auto` (count `None`) or `auto/N`.
    Auto(Option<usize>),
}

/// Parses `--shard K/N`, `auto` or `auto/N`.
///
/// # Errors
/// Not of that form, N = 0, or K ≥ N.
pub fn parse_shard(s: &str) -> Result<ShardArg, String> {
    if s == "auto" {
        return Ok(ShardArg::Auto(None));
    }
    let (k, n) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected K/N (e.g. 0/4), auto or auto/N"))?;
    let n: usize = n.parse().map_err(|_| format!("`{n}` is not a shard count"))?;
    if n == 0 {
        return Err(format!("shard count 0 in `{s}`: N must be at least 1"));
    }
    if k == "auto" {
        return Ok(ShardArg::Auto(Some(n)));
    }
    let k: usize = k.parse().map_err(|_| format!("`{k}` is not a shard index (a number or auto)"))?;
    if k >= n {
        return Err(format!("shard {k}/{n}: K must be in 0..N"));
    }
    Ok(ShardArg::Fixed(k, n))
}

impl ShardArg {
    /// The slice (K, N), `auto` resolved from this process's environment.
    ///
    /// # Errors
    /// As [`resolve_auto`].
    pub fn resolve(self) -> Result<(usize, usize)> {
        match self {
            Self::Fixed(k, n) => Ok((k, n)),
            Self::Auto(count) => resolve_auto(count, |name| std::env::var(name).ok()),
        }
    }
}

/// Resolves `--shard auto[/count]` from the variables that `env` returns (see the module
/// docs for the rules).
///
/// # Errors
/// No job array in the environment, a variable that is not a number, no shard count
/// where the array does not give one, or an index outside `0..N`; each message names
/// the variable and says what to give instead.
pub fn resolve_auto(count: Option<usize>, env: impl Fn(&str) -> Option<String>) -> Result<(usize, usize)> {
    let num = |name: &str| -> Result<Option<usize>> {
        match env(name) {
            None => Ok(None),
            Some(v) => match v.trim().parse::<usize>() {
                Ok(x) => Ok(Some(x)),
                Err(_) => bail!("--shard auto: {name}={v:?} is not a non-negative integer"),
            },
        }
    };
    let given = match count {
        Some(n) => Some(n),
        None => match num(SHARD_COUNT_VAR)? {
            Some(0) => bail!("--shard auto: {SHARD_COUNT_VAR}=0: the shard count must be at least 1"),
            n => n,
        },
    };
    let (k, n, source) = if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        let n = match given {
            Some(n) => n,
            None => slurm_array_count(&num)?,
        };
        (id, n, "SLURM_ARRAY_TASK_ID")
    } else if let Some(index) = num("JOB_COMPLETION_INDEX")? {
        let Some(n) = given else {
            bail!(
                "--shard auto: JOB_COMPLETION_INDEX={index} gives the shard index but not the count; give it as --shard auto/N (N = the Job's completions) or in {SHARD_COUNT_VAR}"
            );
        };
        (index, n, "JOB_COMPLETION_INDEX")
    } else {
        bail!(
            "--shard auto: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; give the shard as --shard K/N"
        );
    };
    if k >= n {
        bail!(
            "--shard auto: {source}={k} is not a shard index of {n} shards (0..{n}); check the array's index range against the shard count"
        );
    }
    Ok((k, n))
}

/// N of a Slurm array that is exactly `0..N-1`.
fn slurm_array_count(num: &dyn Fn(&str) -> Result<Option<usize>>) -> Result<usize> {
    let (Some(count), Some(min), Some(max)) = (num("SLURM_ARRAY_TASK_COUNT")?, num("SLURM_ARRAY_TASK_MIN")?, num("SLURM_ARRAY_TASK_MAX")?)
    else {
        bail!(
            "--shard auto: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT, _MIN or _MAX is not; give the count as --shard auto/N or in {SHARD_COUNT_VAR}"
        );
    };
    let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1);
    if min != 0 || max + 1 != count || step != 1 {
        bail!(
            "--shard auto: this Slurm array (indices {min}..={max}, {count} tasks, step {step}) is not 0..N-1, so it does not tell the shard count (a resubmission of some indices, or a step); give the count as --shard auto/N or in {SHARD_COUNT_VAR} (e.g. sbatch --array=3,7 --export=ALL,{SHARD_COUNT_VAR}=16 ...)"
        );
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |name| vars.iter().find(|(k, _)| *k == name).map(|(_, v)| (*v).to_owned())
    }

    fn slurm(id: &str, min: &str, max: &str, count: &str) -> Vec<(&'static str, String)> {
        vec![
            ("SLURM_ARRAY_TASK_ID", id.to_owned()),
            ("SLURM_ARRAY_TASK_MIN", min.to_owned()),
            ("SLURM_ARRAY_TASK_MAX", max.to_owned()),
            ("SLURM_ARRAY_TASK_COUNT", count.to_owned()),
        ]
    }

    fn resolve(count: Option<usize>, vars: &[(&'static str, String)]) -> Result<(usize, usize)> {
        let pairs: Vec<(&str, &str)> = vars.iter().map(|(k, v)| (*k, v.as_str())).collect();
        resolve_auto(count, env(&pairs))
    }

    #[test]
    fn parses_fixed_and_auto_forms() {
        assert_eq!(parse_shard("3/16"), Ok(ShardArg::Fixed(3, 16)));
        assert_eq!(parse_shard("auto"), Ok(ShardArg::Auto(None)));
        assert_eq!(parse_shard("auto/16"), Ok(ShardArg::Auto(Some(16))));
        for bad in ["16/16", "1/0", "auto/0", "x/4", "3", "auto/x", "-1/4", ""] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_zero_based_slurm_array_gives_index_and_count() {
        assert_eq!(resolve(None, &slurm("0", "0", "15", "16")).unwrap(), (0, 16));
        assert_eq!(resolve(None, &slurm("15", "0", "15", "16")).unwrap(), (15, 16));
        // `--array=0-15%4` (at most 4 at a time) is still 0..15.
        assert_eq!(resolve(None, &slurm("7", "0", "15", "16")).unwrap(), (7, 16));
    }

    #[test]
    fn a_resubmission_needs_the_count_and_then_keeps_the_index() {
        // `sbatch --array=3,7`: two tasks, indices 3 and 7.
        let vars = slurm("7", "3", "7", "2");
        let e = resolve(None, &vars).unwrap_err().to_string();
        assert!(e.contains("not 0..N-1") && e.contains(SHARD_COUNT_VAR), "{e}");
        assert_eq!(resolve(Some(16), &vars).unwrap(), (7, 16));
        let mut with_var = vars.clone();
        with_var.push((SHARD_COUNT_VAR, "16".to_owned()));
        assert_eq!(resolve(None, &with_var).unwrap(), (7, 16));
        // The flag wins over the variable.
        assert_eq!(resolve(Some(8), &with_var).unwrap(), (7, 8));
        // A stepped array is not 0..N-1 either.
        let mut stepped = slurm("2", "0", "14", "8");
        stepped.push(("SLURM_ARRAY_TASK_STEP", "2".to_owned()));
        assert!(resolve(None, &stepped).is_err());
    }

    #[test]
    fn kubernetes_needs_the_count() {
        let vars = vec![("JOB_COMPLETION_INDEX", "5".to_owned())];
        let e = resolve(None, &vars).unwrap_err().to_string();
        assert!(e.contains("JOB_COMPLETION_INDEX=5") && e.contains("auto/N"), "{e}");
        assert_eq!(resolve(Some(16), &vars).unwrap(), (5, 16));
    }

    #[test]
    fn bad_environments_are_named() {
        let e = resolve(None, &[]).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID") && e.contains("--shard K/N"), "{e}");
        let e = resolve(Some(4), &[("JOB_COMPLETION_INDEX", "4".to_owned())]).unwrap_err().to_string();
        assert!(e.contains("JOB_COMPLETION_INDEX=4") && e.contains("0..4"), "{e}");
        let e = resolve(None, &slurm("x", "0", "3", "4")).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_ID=\"x\""), "{e}");
        let e = resolve(None, &[("SLURM_ARRAY_TASK_ID", "1".to_owned())]).unwrap_err().to_string();
        assert!(e.contains("SLURM_ARRAY_TASK_COUNT"), "{e}");
        let e = resolve(None, &[("JOB_COMPLETION_INDEX", "1".to_owned()), (SHARD_COUNT_VAR, "0".to_owned())]).unwrap_err().to_string();
        assert!(e.contains("at least 1"), "{e}");
    }
}
