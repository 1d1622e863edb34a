//! dsas-server library: the tonic service, usable in-process (e.g. by `dsas demo`).
