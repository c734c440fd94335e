# Merges the shards written by campaign-indexed-job.yaml into /results/merged.
# `platoon campaign merge` refuses missing or duplicate shards, so running it
# before every index has completed fails cleanly (exit code 2) and writes nothing.
apiVersion: batch/v1
kind: Job
metadata:
  name: platoon-merge
spec:
  completions: 1
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: platoon:latest
          command: ["sh", "-c"]
          args:
            - exec platoon campaign merge /results/shard-* --out /results/merged
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: platoon-results
