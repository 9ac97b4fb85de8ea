-- The exact gradient (SPEC section 6, "Gradient") and L-BFGS-B searches (SPEC section 7).
-- A worker asked `"gradient": true` answers `band_gradient`, dL_b / dd_i for every band;
-- the simulation cache keeps those rows, every evaluation row keeps the gradient of its
-- value, and L-BFGS-B searches are a new phase. Rows stored before this migration keep
-- NULL gradients: nothing computed one for them.

-- SQLite cannot widen a CHECK constraint in place, so `evaluations` is rebuilt with
-- 'lbfgsb' among its phases (the rows copied as they are), then given its gradient.
CREATE TABLE evaluations_new (
    job_id          TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    seq             INTEGER NOT NULL CHECK (seq >= 0),
    x               BLOB NOT NULL,
    x_json          TEXT NOT NULL,
    densities       BLOB NOT NULL,
    densities_json  TEXT NOT NULL,
    band_energy     REAL,
    band_energies   TEXT,
    value_bits      BLOB NOT NULL,
    value           REAL,
    source          TEXT NOT NULL CHECK (source IN ('worker', 'cache')),
    worker          TEXT,
    elapsed_s       REAL NOT NULL,
    time_step       REAL,
    steps           INTEGER,
    failure         TEXT,
    created_at      TEXT NOT NULL,
    phase           TEXT NOT NULL DEFAULT 'powell'
        CHECK (phase IN ('powell', 'screen', 'polish', 'lbfgsb')),
    start           INTEGER NOT NULL DEFAULT 0 CHECK (start >= 0),
    step            INTEGER NOT NULL DEFAULT 0 CHECK (step >= 0),
    -- d value / d densities (the job's band_gradient row over the baseline): one f64 per
    -- crystal layer, exact bits; NULL when none was computed.
    gradient        BLOB,
    -- Readable copy of the gradient (a JSON array); NULL with it.
    gradient_json   TEXT,
    PRIMARY KEY (job_id, seq)
);

INSERT INTO evaluations_new (job_id, seq, x, x_json, densities, densities_json, band_energy,
        band_energies, value_bits, value, source, worker, elapsed_s, time_step, steps,
        failure, created_at, phase, start, step)
    SELECT job_id, seq, x, x_json, densities, densities_json, band_energy, band_energies,
        value_bits, value, source, worker, elapsed_s, time_step, steps, failure, created_at,
        phase, start, step
    FROM evaluations;

DROP TABLE evaluations;
ALTER TABLE evaluations_new RENAME TO evaluations;
CREATE UNIQUE INDEX evaluations_search ON evaluations (job_id, phase, start, step);

-- The band gradients a worker returned for a cached simulation: per band 4 f64 bits (the
-- band's edges, as in `bands`) then one f64 per crystal layer, exact bits. NULL when the
-- simulation was never asked for a gradient: such an entry does not answer a search that
-- needs one (the coordinator asks a worker again and merges the richer answer in).
ALTER TABLE simulations ADD COLUMN gradients BLOB;
-- Readable copy: [{"band": {...}, "gradient": [...]}, ...].
ALTER TABLE simulations ADD COLUMN gradients_json TEXT;
-- The worker's `smooth` (1 or 0) with the gradients; NULL without them.
ALTER TABLE simulations ADD COLUMN smooth INTEGER CHECK (smooth IN (0, 1));

-- An L-BFGS-B result: its densities (exact; a Powell result's are d(result_x), NULL in
-- rows stored before this migration), `jac` (one f64 per crystal layer) and `njev`. An
-- L-BFGS-B result has no `result_direc` (NULL).
ALTER TABLE jobs ADD COLUMN result_densities BLOB;
ALTER TABLE jobs ADD COLUMN result_jac BLOB;
ALTER TABLE jobs ADD COLUMN result_njev INTEGER;
