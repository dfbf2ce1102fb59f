# A campaign as a Kubernetes Indexed Job: pod I of N runs the cases k with k mod N = I
# (JOB_COMPLETION_INDEX is I) into its own folder on a shared volume; merge afterwards with
#
#   passive-impedance sweep merge /campaign/shards/*/push_campaign --out /campaign/results
#
# A failed or pre-empted pod is restarted by the Job and skips the cases it had completed.
apiVersion: batch/v1
kind: Job
metadata:
  name: push-campaign
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: passive-impedance:latest   # an image with the binary and the repository's sweeps/ and scenes/
          workingDir: /opt/passive-impedance
          command: ["/bin/sh", "-c"]
          args:
            - passive-impedance sweep sweeps/push_campaign.ron
              --shard "${JOB_COMPLETION_INDEX}/8" --jobs 2
              --out "/campaign/shards/${JOB_COMPLETION_INDEX}"
          resources:
            requests: { cpu: "2", memory: "256Mi" }
          volumeMounts:
            - { name: campaign, mountPath: /campaign }
      volumes:
        - name: campaign
          persistentVolumeClaim: { claimName: campaign }
