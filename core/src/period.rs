//! The scenario's three data periods, by name.

choice! {
    /// Which of the scenario's periods.
    pub enum PeriodName, "period" {
        Train => "train",
        Test => "test",
        /// Held out of both: hyper-parameters and the shipped model are chosen here, never on test.
        Validation => "validation",
    }
}
