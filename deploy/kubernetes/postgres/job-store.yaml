# JSON 6902 operations on the base Deployment: the job store from the Secret, and job limits.
# The base's per-pod SQLite (GNPN_DATA_DIR) is then unused.
- op: add
  path: /spec/template/spec/containers/0/env/-
  value:
    name: GNPN_JOB_STORE
    valueFrom:
      secretKeyRef:
        name: gnpn-job-store
        key: url
# A pod that stops renewing a job's lease for 15 s (killed, node lost) loses it; another pod
# reruns the job. Heartbeats (lease, progress, cancel) every 0.5 s.
- op: add
  path: /spec/template/spec/containers/0/env/-
  value:
    name: GNPN_JOB_LEASE_S
    value: "15"
- op: add
  path: /spec/template/spec/containers/0/env/-
  value:
    name: GNPN_MAX_JOB_TIME_LIMIT_MS
    value: "600000"
- op: add
  path: /spec/template/spec/containers/0/env/-
  value:
    name: GNPN_MAX_QUEUED_JOBS
    value: "1000"
