//! Reading run files and writing what follows from them, running nothing: tables and
//! `summary.md` (`report`), figures (`figures`), sample efficiency (`efficiency`), learning
//! curves (`curves`), probability of improvement and performance profiles (`reliability`), the
//! paper's claims (`claims`), real-robot conformance over seeds (`conformance`), statistics
//! over seeds (`stats`), dataset inspection (`inspect`) and conclusions across worlds of several
//! dataset seeds (`worlds`).

pub mod claims;
pub mod compare;
pub mod conformance;
pub mod curves;
pub mod efficiency;
pub mod figures;
pub mod inspect;
pub mod reliability;
pub mod report;
pub mod stats;
pub mod worlds;
