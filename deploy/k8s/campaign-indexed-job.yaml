# One shard per index of a Kubernetes Indexed Job. Each pod runs
# `platoon campaign run ... --shard-from-env --shard-count N`, which reads the
# JOB_COMPLETION_INDEX (0-based) that the Job controller sets, and writes
# /results/shard-<K> on a shared volume. Keep `completions`, `parallelism`
# and `--shard-count` equal to N. Apply deploy/k8s/merge-job.yaml afterwards
# (or run it from a workflow once this Job is Complete).
apiVersion: batch/v1
kind: Job
metadata:
  name: platoon-campaign
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: platoon:latest
          command: ["sh", "-c"]
          args:
            - >-
              exec platoon campaign run /campaigns/coverage.toml
              --shard-from-env --shard-count 8 --resume
              --out /results/shard-$((JOB_COMPLETION_INDEX + 1))
          volumeMounts:
            - name: campaigns
              mountPath: /campaigns
              readOnly: true
            - name: results
              mountPath: /results
      volumes:
        - name: campaigns
          configMap:
            name: platoon-campaigns
        - name: results
          persistentVolumeClaim:
            claimName: platoon-results
