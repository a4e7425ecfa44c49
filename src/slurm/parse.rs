//! Reading what Slurm's commands print, and writing array index lists.

use super::{Job, Queue};

/// `squeue -h -r -o '%i|%T|%r|%j'` output: one job or array task per line.
pub fn parse_queue(text: &str) -> Queue {
    let mut q = Queue::new();
    for line in text.lines() {
        let mut f = line.splitn(4, '|');
        let (Some(id), Some(state), Some(reason)) = (f.next(), f.next(), f.next()) else {
            continue;
        };
        let id = id.trim();
        if id.is_empty() {
            continue;
        }
        q.insert(
            id.to_string(),
            Job {
                state: state.trim().to_string(),
                reason: reason.trim().to_string(),
                name: f.next().unwrap_or("").trim().to_string(),
            },
        );
    }
    q
}

/// The fields of `scontrol show job -o` that say how a job ended.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JobRecord {
    pub state: String,
    pub reason: String,
    pub exit_code: String,
}

/// The first record of `scontrol show job -o` output (`Key=Value` words on one line).
pub fn parse_job_record(text: &str) -> Option<JobRecord> {
    let line = text.lines().find(|l| l.contains("JobState="))?;
    let get = |key: &str| {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(key).map(|v| v.to_string()))
            .unwrap_or_default()
    };
    Some(JobRecord {
        state: get("JobState="),
        reason: get("Reason="),
        exit_code: get("ExitCode="),
    })
}

/// An `sbatch --array` list for sorted, distinct indices: `0-3,5,7-8`.
pub fn array_spec(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let start = indices[i];
        let mut end = start;
        while i + 1 < indices.len() && indices[i + 1] == end + 1 {
            end += 1;
            i += 1;
        }
        parts.push(if end == start {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        i += 1;
    }
    parts.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queue_lines() {
        let q = parse_queue(
            "12_0|COMPLETED|None|demcal-ab-N200-s000-t1\n12_1|PENDING|Resources|demcal-ab-N200-s000-t1\n13|PENDING|DependencyNeverSatisfied|x|y\n\n",
        );
        assert_eq!(q.len(), 3);
        assert_eq!(q["12_1"].reason, "Resources");
        assert_eq!(q["13"].name, "x|y");
        assert_eq!(q["12_0"].state, "COMPLETED");
    }

    #[test]
    fn job_records() {
        let r = parse_job_record(
            "JobId=14 ArrayJobId=14 ArrayTaskId=1 JobName=wrap JobState=FAILED Reason=NonZeroExitCode Dependency=(null) ExitCode=3:0 RunTime=00:00:01\n",
        )
        .unwrap();
        assert_eq!(
            r,
            JobRecord {
                state: "FAILED".into(),
                reason: "NonZeroExitCode".into(),
                exit_code: "3:0".into()
            }
        );
        assert!(parse_job_record("Job 2_2 not found").is_none());
    }

    #[test]
    fn array_lists() {
        assert_eq!(array_spec(&[0, 1, 2, 3]), "0-3");
        assert_eq!(array_spec(&[0, 1, 2, 3, 5, 7, 8]), "0-3,5,7-8");
        assert_eq!(array_spec(&[4]), "4");
        assert_eq!(array_spec(&[]), "");
        assert_eq!(super::super::array_of("12_3"), "12");
        assert_eq!(super::super::array_of("12"), "12");
    }
}
