-- The coordinator's store (issue 5). Applied at start by `sqlx::migrate!("../migrations")`;
-- never edit a migration once applied: add the next numbered file instead.
--
-- Exactness: every number that a resumed search depends on is kept as a BLOB of
-- little-endian IEEE-754 f64 bits (8 bytes per value), so NaN, infinities and -0.0 survive
-- bit for bit (SQLite turns a NaN REAL into NULL and may store an integral REAL as an
-- integer). The REAL and *_json columns beside them are readable copies for people and
-- SQL; a non-finite value is NULL there.

-- One search. `spec` is the validated job request as JSON with every default filled in.
CREATE TABLE jobs (
    id              TEXT PRIMARY KEY NOT NULL,
    name            TEXT NOT NULL,
    spec            TEXT NOT NULL,
    -- proto::Experiment::fingerprint of the spec's experiment: the cache key prefix.
    fingerprint     TEXT NOT NULL,
    status          TEXT NOT NULL
        CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    created_at      TEXT NOT NULL,
    updated_at      TEXT NOT NULL,
    -- L(d = 1, band): the homogeneous column's band energy, exact bits; NULL until measured.
    baseline_bits   BLOB,
    baseline        REAL,
    -- 'worker' or 'cache': where the baseline simulation came from.
    baseline_source TEXT,
    -- The SciPy-named result, set when the search finished (status 'succeeded').
    result_x        BLOB,
    result_fun      BLOB,
    result_nfev     INTEGER,
    result_nit      INTEGER,
    result_status   INTEGER,
    result_message  TEXT,
    -- Final direction set: Nc rows of Nc f64, row-major bits.
    result_direc    BLOB,
    -- Why the job failed (status 'failed').
    error           TEXT
);

CREATE INDEX jobs_status ON jobs (status);
CREATE INDEX jobs_created ON jobs (created_at);

-- Every objective call of a job, in call order: seq 0, 1, 2, ... without gaps. Written and
-- committed before the search sees the value; a resumed search replays these rows.
CREATE TABLE evaluations (
    job_id          TEXT NOT NULL REFERENCES jobs (id) ON DELETE CASCADE,
    seq             INTEGER NOT NULL CHECK (seq >= 0),
    -- The unknowns X: exact bits, and a readable JSON array.
    x               BLOB NOT NULL,
    x_json          TEXT NOT NULL,
    -- d(X): exact bits, and readable JSON.
    densities       BLOB NOT NULL,
    densities_json  TEXT NOT NULL,
    -- L for the job's band (NULL when the simulation failed).
    band_energy     REAL,
    -- Every band the simulation was asked for: [{"band": {...}, "energy": L}, ...].
    band_energies   TEXT,
    -- The normalised value the search was given, exact bits (NaN when the simulation failed).
    value_bits      BLOB NOT NULL,
    -- Readable copy of the value; NULL when it is NaN or infinite.
    value           REAL,
    source          TEXT NOT NULL CHECK (source IN ('worker', 'cache')),
    -- Worker that simulated it (for a cache hit: the worker of the cached simulation).
    worker          TEXT,
    -- The worker's own elapsed_s; 0 for a cache hit.
    elapsed_s       REAL NOT NULL,
    time_step       REAL,
    steps           INTEGER,
    -- The worker's simulation_failed message when the simulation went unstable.
    failure         TEXT,
    created_at      TEXT NOT NULL,
    PRIMARY KEY (job_id, seq)
);

-- Simulations shared by every job: keyed by experiment fingerprint and the exact bits of
-- the density vector, holding the band energies of every band asked for so far.
CREATE TABLE simulations (
    fingerprint     TEXT NOT NULL,
    densities       BLOB NOT NULL,
    -- Per band 5 f64 bits: omega_min, omega_max, mu_min, mu_max (over pi), energy.
    bands           BLOB NOT NULL,
    -- Readable copy: [{"band": {...}, "energy": L}, ...].
    bands_json      TEXT NOT NULL,
    time_step       REAL NOT NULL,
    steps           INTEGER NOT NULL,
    elapsed_s       REAL NOT NULL,
    worker          TEXT NOT NULL,
    created_at      TEXT NOT NULL,
    updated_at      TEXT NOT NULL,
    PRIMARY KEY (fingerprint, densities)
);

-- Workers the coordinator knows: from --worker (static) or registration (heartbeat).
CREATE TABLE workers (
    url             TEXT PRIMARY KEY NOT NULL,
    slots           INTEGER NOT NULL CHECK (slots >= 1),
    -- 1 for a --worker URL (health-checked), 0 for a registered one (heartbeats).
    static          INTEGER NOT NULL,
    first_seen      TEXT NOT NULL,
    last_seen       TEXT NOT NULL
);
