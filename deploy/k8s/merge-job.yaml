# The merge after every index of demospeedup-label completed (see label-job.yaml).
apiVersion: batch/v1
kind: Job
metadata:
  name: demospeedup-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: demospeedup:latest
          command: ["demospeedup", "label", "--proxy", "/data/proxy", "--out", "/data/label",
                    "--merge", "--samples", "10"]
          resources:
            requests: {cpu: "2", memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: demospeedup-data}
