-- Spectra of single points (issue 16: the coordinator never simulates). A report that
-- draws a job's best point asks the worker pool for it once (`"spectrum": true`) and keeps
-- the answer here; every later report draws from this row.
CREATE TABLE spectra (
    -- proto::Experiment::fingerprint of the experiment, as in `simulations`.
    fingerprint TEXT NOT NULL,
    -- The exact bits of the density vector (8 bytes per value, little-endian).
    densities   BLOB NOT NULL,
    -- The worker's response (proto::EvaluationResponse JSON, spectrum grid included).
    response    TEXT NOT NULL,
    -- The worker that answered.
    worker      TEXT NOT NULL,
    created_at  TEXT NOT NULL,
    PRIMARY KEY (fingerprint, densities)
);
