# A fly Monte Carlo as a Kubernetes Indexed Job (issue 22): pod I of N runs
# shard I/N of the seeds and writes /data/fly/part-I.json; the merge Job
# joins them into /data/fly/report.json (run it after the first completes).
apiVersion: batch/v1
kind: Job
metadata:
  name: fly
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: fly
          image: aerograsp:latest
          command: ["sh", "-c"]
          args:
            - >-
              aerograsp fly --scenario /data/scenarios/clamp_moving.toml --runs 200
              --db-dir /data/grasp-db --shard "${JOB_COMPLETION_INDEX}/4"
              --report "/data/fly/part-${JOB_COMPLETION_INDEX}.json"
          resources:
            requests: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: aerograsp-data}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: fly-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: aerograsp:latest
          command: ["sh", "-c"]
          args:
            - aerograsp merge /data/fly/part-*.json --out /data/fly/report.json --json
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: aerograsp-data}
