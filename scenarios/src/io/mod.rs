//! The files the commands share: the one resumable JSONL log of sweeps and datasets
//! ([`jsonl`]).

pub mod jsonl;
