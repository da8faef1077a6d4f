//! The closed sets of the domain: submission, job and result states and the track settings
//! that take one of a few values. Each is an enum whose text form is the one the schema's
//! `CHECK` constraints allow, the API accepts and the pages show; rows are decoded into them
//! when they are read, so a value the schema does not allow is a decoding error, never a
//! silent default. (The evaluator's `AlignMode` and `Format` are the other two closed sets.)
//! The Table-2 metadata of a submission is defined here too, once for the row, the API, the
//! forms and the command line.

/// Defines an enum whose variants have one text form each, used by serde (JSON and forms),
/// sqlx (TEXT on either engine) and `Display`/`FromStr`.
macro_rules! closed_set {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant),+
        }

        // Written here rather than derived: utoipa's derive does not see the `rename` of a
        // variant whose text comes from this macro, and listed the Rust names (`Queued`)
        // where the API sends the texts (`queued`).
        impl utoipa::PartialSchema for $name {
            fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
                utoipa::openapi::schema::ObjectBuilder::new()
                    .schema_type(utoipa::openapi::schema::Type::String)
                    .enum_values(Some([$($text),+]))
                    .into()
            }
        }

        impl utoipa::ToSchema for $name {}

        impl<DB: sqlx::Database> sqlx::Type<DB> for $name
        where
            str: sqlx::Type<DB>,
        {
            fn type_info() -> DB::TypeInfo {
                <str as sqlx::Type<DB>>::type_info()
            }
            fn compatible(ty: &DB::TypeInfo) -> bool {
                <str as sqlx::Type<DB>>::compatible(ty)
            }
        }

        impl<'q, DB: sqlx::Database> sqlx::Encode<'q, DB> for $name
        where
            &'q str: sqlx::Encode<'q, DB>,
        {
            fn encode_by_ref(
                &self,
                buf: &mut <DB as sqlx::Database>::ArgumentBuffer,
            ) -> Result<sqlx::encode::IsNull, sqlx::error::BoxDynError> {
                <&'q str as sqlx::Encode<'q, DB>>::encode(self.as_str(), buf)
            }
        }

        impl<'r, DB: sqlx::Database> sqlx::Decode<'r, DB> for $name
        where
            &'r str: sqlx::Decode<'r, DB>,
        {
            fn decode(
                value: <DB as sqlx::Database>::ValueRef<'r>,
            ) -> Result<Self, sqlx::error::BoxDynError> {
                let text = <&'r str as sqlx::Decode<'r, DB>>::decode(value)?;
                Ok(text.parse::<Self>()?)
            }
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
        /// The best of the ones the team selected (at most `max_selected`, until the close);
        /// with none selected, the one that ranks best on the public sequences.
        Selected = "selected",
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

closed_set! {
    /// Which part of a track's test data a sequence belongs to (Kaggle's public / private
    /// leaderboard): private sequences are shown and ranked only after the reveal.
    Split {
        Public = "public",
        Private = "private",
    }
}

closed_set! {
    /// What the final leaderboard (after the reveal) ranks on.
    FinalRanking {
        /// Every sequence, public and private.
        All = "all",
        /// The private sequences only.
        Private = "private",
    }
}

closed_set! {
    /// A leaderboard's phase: `public` ranks on the public sequences only (before the reveal,
    /// and kept afterwards); `final` on what the track's `final_ranking` says, after the reveal.
    Phase {
        Public = "public",
        Final = "final",
    }
}

/// The metadata a team gives with a submission (the columns of the paper's Table 2). This
/// struct is the one definition of the fields: the row flattens it, the API and the pages
/// read forms with [`Metadata::from_fields`], and `slamboard submit` takes the same fields as
/// flags and sends [`Metadata::pairs`].
#[derive(
    Debug,
    Clone,
    Default,
    PartialEq,
    serde::Serialize,
    serde::Deserialize,
    sqlx::FromRow,
    clap::Args,
    utoipa::ToSchema,
)]
pub struct Metadata {
    /// Method name (the team's name when empty).
    #[arg(long, default_value = "", hide_default_value = true)]
    pub method: String,
    /// What the method does.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub description: String,
    /// Link to the paper.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub paper_url: String,
    /// Link to the code.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub code_url: String,
    /// Kind of odometry (e.g. LiDAR-inertial).
    #[arg(long, default_value = "", hide_default_value = true)]
    pub odometry_type: String,
    /// Sensors used.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub sensors: String,
    /// Hardware it ran on.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub hardware: String,
    /// Runtime per frame, ms.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub runtime_ms: String,
    /// CPU / GPU use, %.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub cpu_gpu: String,
    /// Memory use.
    #[arg(long, default_value = "", hide_default_value = true)]
    pub ram: String,
}

impl Metadata {
    /// Builds the metadata from a lookup of field name to text (a form); an empty method is
    /// `default_method` (the team's name).
    pub fn from_fields(mut get: impl FnMut(&str) -> String, default_method: &str) -> Self {
        let mut m = Self {
            method: get("method"),
            description: get("description"),
            paper_url: get("paper_url"),
            code_url: get("code_url"),
            odometry_type: get("odometry_type"),
            sensors: get("sensors"),
            hardware: get("hardware"),
            runtime_ms: get("runtime_ms"),
            cpu_gpu: get("cpu_gpu"),
            ram: get("ram"),
        };
        if m.method.trim().is_empty() {
            default_method.clone_into(&mut m.method);
        }
        m
    }

    /// The fields as `(form name, value)` pairs, in Table 2's order.
    pub fn pairs(&self) -> [(&'static str, &str); 10] {
        [
            ("method", &self.method),
            ("description", &self.description),
            ("paper_url", &self.paper_url),
            ("code_url", &self.code_url),
            ("odometry_type", &self.odometry_type),
            ("sensors", &self.sensors),
            ("hardware", &self.hardware),
            ("runtime_ms", &self.runtime_ms),
            ("cpu_gpu", &self.cpu_gpu),
            ("ram", &self.ram),
        ]
    }

    /// The form names of the fields, in Table 2's order.
    pub fn names() -> [&'static str; 10] {
        Self::default().pairs().map(|(name, _)| name)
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
