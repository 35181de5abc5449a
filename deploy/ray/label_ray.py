#!/usr/bin/env python3
"""Sharded labelling on a running Ray cluster: one `ray job submit -- demospeedup label --shard
i/n ...` per shard, then, once every shard succeeded, the merge as one more job.

    python deploy/ray/label_ray.py --address http://HEAD:8265 --shards 8 \
        --proxy /shared/proxy --out /shared/label -- --samples 10

Paths must be visible to the cluster's nodes (a shared file system): every job writes into the
same --out. Flags after `--` go to every shard and to the merge unchanged (the merge checks that
the shards' manifests match them). Prints one JSON line with the jobs and their states.
"""

import argparse
import json
import shlex
import sys
import time

from ray.job_submission import JobStatus, JobSubmissionClient

DONE = {JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.STOPPED}


def wait(client, job_ids, poll):
    """Waits until every job has finished; returns {job_id: status}."""
    states = {}
    while True:
        states = {j: client.get_job_status(j) for j in job_ids}
        if all(s in DONE for s in states.values()):
            return states
        time.sleep(poll)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--address", default="http://127.0.0.1:8265", help="the Ray dashboard / job server")
    p.add_argument("--shards", type=int, required=True)
    p.add_argument("--proxy", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--demospeedup", default="demospeedup", help="the binary, as the nodes see it")
    p.add_argument("--entrypoint-cpus", type=float, default=0,
                   help="CPUs Ray reserves per job (1 on a small local head runs them one at a time)")
    p.add_argument("--poll", type=float, default=2.0)
    p.add_argument("flags", nargs=argparse.REMAINDER, help="-- then label flags for every job")
    a = p.parse_args()
    if a.shards < 1:
        p.error("--shards: expected ≥ 1")
    flags = [f for f in a.flags if f != "--"]
    client = JobSubmissionClient(a.address)
    base = [a.demospeedup, "label", "--proxy", a.proxy, "--out", a.out] + flags

    def submit(extra):
        return client.submit_job(
            entrypoint=shlex.join(base + extra),
            entrypoint_num_cpus=a.entrypoint_cpus,
        )

    shard_jobs = [submit(["--shard", f"{i}/{a.shards}"]) for i in range(a.shards)]
    states = wait(client, shard_jobs, a.poll)
    failed = [j for j, s in states.items() if s != JobStatus.SUCCEEDED]
    result = {"shards": {j: str(s) for j, s in states.items()}}
    if failed:
        for j in failed:
            sys.stderr.write(f"--- {j} ({states[j]}):\n{client.get_job_logs(j)[-4000:]}\n")
        result["merge"] = None
        print(json.dumps(result))
        return 1
    merge = submit(["--merge"])
    state = wait(client, [merge], a.poll)[merge]
    result["merge"] = {merge: str(state)}
    if state != JobStatus.SUCCEEDED:
        sys.stderr.write(client.get_job_logs(merge)[-4000:])
    print(json.dumps(result))
    return 0 if state == JobStatus.SUCCEEDED else 1


if __name__ == "__main__":
    sys.exit(main())
