//! A claim and its verdict: the levels, the precision targets of numbers, and [`judge`], the
//! rule that turns a number's interval into a verdict against the paper's value.

/// The verdict on one claim, in four levels (and "not measured" where the runs are missing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// A number: the interval contains the paper's value (widened by the paper's SE where it
    /// gives one) and meets the claim kind's [`Precision`]. An ordering: the interval lies on
    /// the claimed side of 0.
    Confirmed,
    /// A number: the interval contains the paper's value but misses the precision target.
    Imprecise,
    /// A number: the effect is reversed (the interval lies beyond no effect, away from the
    /// paper's value). An ordering: the interval lies on the other side of 0.
    Contradicted,
    /// A number farther from no effect than the paper's: the interval excludes the paper's
    /// value on that side.
    Larger,
    /// A number nearer to no effect than the paper's (or, for Table I, below the band).
    Smaller,
    /// An ordering the seeds do not separate (its text states the largest effect they rule out).
    Inconclusive,
    /// Not committed, or too few seeds.
    NotMeasured,
}

impl Verdict {
    /// Every verdict, in the order the summary line counts them.
    pub const ALL: [Verdict; 7] = [
        Verdict::Confirmed,
        Verdict::Imprecise,
        Verdict::Larger,
        Verdict::Smaller,
        Verdict::Contradicted,
        Verdict::Inconclusive,
        Verdict::NotMeasured,
    ];

    /// The verdict as the table writes it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Confirmed => "confirmed",
            Verdict::Imprecise => "consistent but imprecise",
            Verdict::Contradicted => "contradicted",
            Verdict::Larger => "larger than the paper",
            Verdict::Smaller => "smaller than the paper",
            Verdict::Inconclusive => "inconclusive",
            Verdict::NotMeasured => "not measured at this scale",
        }
    }
}

/// The precision a number's interval must reach for a verdict of [`Verdict::Confirmed`],
/// declared per kind of claim.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Precision {
    /// Half the interval's width at most this (relative changes: 0.05, five points of the
    /// relative change).
    HalfWidth(f64),
    /// Both ends finite and positive, upper / lower at most this (data factors: 2).
    Ratio(f64),
}

impl Precision {
    /// Whether `interval` meets the target.
    pub fn met(self, (lo, hi): (f64, f64)) -> bool {
        match self {
            Precision::HalfWidth(w) => (hi - lo) / 2.0 <= w,
            Precision::Ratio(r) => lo > 0.0 && hi.is_finite() && hi / lo <= r,
        }
    }
}

/// The precision target of a relative change (a half-width of 5 points).
pub const RELATIVE_PRECISION: Precision = Precision::HalfWidth(0.05);

/// The precision target of a data factor (upper / lower at most 2).
pub const FACTOR_PRECISION: Precision = Precision::Ratio(2.0);

/// One claim, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Claim {
    /// The paper's section (RQ1, RQ2, Table I, RQ3).
    pub section: &'static str,
    /// What is claimed, as this harness tests it.
    pub claim: String,
    /// The paper's statement and number.
    pub paper: String,
    /// This harness's value with its uncertainty (or what is missing).
    pub value: String,
    /// The verdict.
    pub verdict: Verdict,
    /// The results directory (relative to the results root).
    pub source: String,
    /// For an ordering-type row (an ordering, a family cell, a family), the two-sided p-value of
    /// its test in the direction it decides (for an undecided row, the smaller of the two),
    /// unadjusted for a cell or single ordering and the family's adjusted one for a family row:
    /// the input of the table-wide Benjamini-Hochberg line. `None` for numbers and Table I.
    pub p_value: Option<f64>,
}

/// A number's verdict: confirmed when `interval` contains `paper` and meets `precision`,
/// consistent but imprecise when it contains it without. Otherwise the number differs from the
/// paper's: *contradicted* only when the effect is reversed (the interval lies beyond "no
/// effect", 0 for a relative change and 1 for a data factor, on the side away from the paper's
/// value); else *larger* or *smaller than the paper* (farther from or nearer to no effect), a
/// smaller one saying whether its direction is still shown (the interval excludes no effect).
pub(super) fn judge(
    interval: (f64, f64),
    paper: f64,
    precision: Precision,
) -> (Verdict, &'static str) {
    if interval.0 <= paper && paper <= interval.1 {
        return if precision.met(interval) {
            (Verdict::Confirmed, "")
        } else {
            (
                Verdict::Imprecise,
                "; the interval misses the precision target",
            )
        };
    }
    let none = match precision {
        Precision::Ratio(_) => 1.0,
        Precision::HalfWidth(_) => 0.0,
    };
    let above = interval.0 > paper;
    // The paper's direction from no effect (a paper value at no effect: the side it lies on).
    let paper_up = paper > none || (paper == none && above);
    if (paper_up && interval.1 < none) || (!paper_up && interval.0 > none) {
        return (
            Verdict::Contradicted,
            "; the effect is reversed (the interval lies beyond no effect)",
        );
    }
    if above == paper_up {
        (
            Verdict::Larger,
            "; farther from no effect than the paper's value",
        )
    } else if interval.0 > none || interval.1 < none {
        (
            Verdict::Smaller,
            "; nearer to no effect than the paper's value, its direction shown",
        )
    } else {
        (
            Verdict::Smaller,
            "; nearer to no effect than the paper's value, its direction not shown",
        )
    }
}

/// Where a method's runs are missing.
pub(super) fn missing(what: &str) -> (String, Verdict) {
    (format!("not committed: {what}"), Verdict::NotMeasured)
}

/// Significance of each cell of a family, one-sided, before Holm's adjustment.
pub(super) const FAMILY_ALPHA: f64 = 0.05;
