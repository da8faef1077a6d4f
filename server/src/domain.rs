//! The closed sets of the domain: submission, job and result states and the track settings
//! that take one of a few values. Each is an enum whose text form is the one the schema's
//! `CHECK` constraints allow, the API accepts and the pages show; rows are decoded into them
//! when they are read, so a value the schema does not allow is a decoding error, never a
//! silent default. (The evaluator's `AlignMode` and `Format` are the other two closed sets.)

/// Defines an enum whose variants have one text form each, used by serde (JSON and forms),
/// sqlx (SQLite TEXT) and `Display`/`FromStr`.
macro_rules! closed_set {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, sqlx::Type)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] #[sqlx(rename = $text)] $variant),+
        }

        impl $name {
            /// Every value, in the order the schema lists them.
            pub const ALL: &[Self] = &[$(Self::$variant),+];

            /// The text form (as stored and as sent).
            pub fn as_str(self) -> &'static str {
                match self {
                    $(Self::$variant => $text),+
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $name {
            type Err = UnknownValue;
            fn from_str(s: &str) -> Result<Self, UnknownValue> {
                match s {
                    $($text => Ok(Self::$variant),)+
                    _ => Err(UnknownValue {
                        value: s.to_owned(),
                        allowed: &[$($text),+],
                    }),
                }
            }
        }
    };
}

/// A text that is not one of a closed set's values.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{value}' is not one of {}", allowed.join(", "))]
pub struct UnknownValue {
    pub value: String,
    pub allowed: &'static [&'static str],
}

closed_set! {
    /// Where a submission is in its life (SPEC 2). `done` and `failed` are scored (a failed
    /// one may still be rescored), `cancelled` is final.
    SubmissionStatus {
        Queued = "queued",
        Running = "running",
        Done = "done",
        Failed = "failed",
        Cancelled = "cancelled",
    }
}

impl SubmissionStatus {
    /// True once evaluation has ended with results or an error (`done` or `failed`).
    pub fn is_scored(self) -> bool {
        matches!(self, Self::Done | Self::Failed)
    }

    /// True while the submission waits for or is in evaluation.
    pub fn is_pending(self) -> bool {
        matches!(self, Self::Queued | Self::Running)
    }
}

closed_set! {
    /// The state of a submission's job in the durable queue (SPEC 8).
    JobState {
        Queued = "queued",
        Running = "running",
        Done = "done",
        Failed = "failed",
        Cancelled = "cancelled",
    }
}

closed_set! {
    /// The outcome of one sequence of a submission.
    ResultStatus {
        Done = "done",
        Failed = "failed",
    }
}

closed_set! {
    /// Who may see a track, or its leaderboard.
    Visibility {
        Public = "public",
        Hidden = "hidden",
    }
}

closed_set! {
    /// How much of the evaluation participants see (SPEC 2, 7).
    Diagnostics {
        /// Hidden-GT tracks: rounded headline numbers only.
        Aggregate = "aggregate",
        /// Tracks whose GT is public: the whole report.
        Full = "full",
    }
}

closed_set! {
    /// The metric that orders a track's table (SPEC 3.7).
    PrimaryMetric {
        /// ATE, ascending.
        Ate = "ate",
        /// R_p, descending.
        RP = "r_p",
        /// R_r, descending.
        RR = "r_r",
    }
}

closed_set! {
    /// Which submission of a team is its entry (SPEC 3.7).
    CountedEntry {
        /// The one that would rank highest.
        Best = "best",
        /// The newest `done` one.
        Latest = "latest",
    }
}

closed_set! {
    /// How per-sequence numbers become a track average (SPEC 3.7).
    Averaging {
        Mean = "mean",
        /// Weighted by GT path length.
        LengthWeighted = "length_weighted",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_reads_back_from_its_text_and_an_unknown_one_names_the_allowed_set() {
        for m in PrimaryMetric::ALL {
            assert_eq!(m.as_str().parse::<PrimaryMetric>(), Ok(*m));
        }
        assert_eq!(
            "r_q".parse::<PrimaryMetric>().map_err(|e| e.to_string()),
            Err("'r_q' is not one of ate, r_p, r_r".to_owned())
        );
        assert_eq!(
            serde_json::to_string(&Averaging::LengthWeighted).expect("serialises"),
            "\"length_weighted\""
        );
        let bad = serde_json::from_str::<Visibility>("\"secret\"")
            .expect_err("not a visibility")
            .to_string();
        assert!(
            bad.contains("public") && bad.contains("hidden"),
            "names the variants: {bad}"
        );
    }
}
