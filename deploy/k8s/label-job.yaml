# Sharded labelling on Kubernetes: an Indexed Job of N pods (JOB_COMPLETION_INDEX = shard), then
# a merge Job. Both mount the same volume at /data holding the proxy and the output folder.
#   kubectl apply -f deploy/k8s/label-job.yaml
#   kubectl wait --for=condition=complete job/demospeedup-label --timeout=24h
#   kubectl apply -f deploy/k8s/merge-job.yaml
# Keep `completions` and the N of `--shard auto/N` equal, and the label flags the same in both
# files (the merge checks every shard's manifest).
apiVersion: batch/v1
kind: Job
metadata:
  name: demospeedup-label
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: label
          image: demospeedup:latest   # an image with the binary and its third_party/ libraries
          command: ["demospeedup", "label", "--proxy", "/data/proxy", "--out", "/data/label",
                    "--shard", "auto/8", "--samples", "10", "--threads", "4"]
          resources:
            requests: {cpu: "4", memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: demospeedup-data}
