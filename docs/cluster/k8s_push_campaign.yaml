# A campaign as a Kubernetes Indexed Job: pod I of N runs the cases k with k mod N = I
# (JOB_COMPLETION_INDEX is I, N is `completions`, repeated in the command) into its own folder on
# a shared volume; merge afterwards, in any pod that mounts the volume, with
#
#   passive-impedance sweep merge /campaign/shards/*/push_campaign --out /campaign/results
#
#   kubectl apply -f docs/cluster/k8s_push_campaign.yaml
#
# Needs Kubernetes 1.29 or later (backoffLimitPerIndex), an image with the binary on PATH and the
# repository's sweeps/, scenes/ and robots/ in workingDir, and a volume that pods on several nodes
# can mount at once (ReadWriteMany: NFS, CephFS, a cloud file store; the claim below asks for one).
# A failed pod is replaced (3 times per index at most), a pre-empted or evicted one without
# counting; either way the new pod skips the cases its index had completed.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: campaign
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests: { storage: 1Gi }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: push-campaign
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 3
  podFailurePolicy:
    rules:
      - action: Ignore
        onPodConditions: [{ type: DisruptionTarget, status: "True" }]
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          # One build on every node: shards of different versions do not merge (so no :latest,
          # which would also be pulled from Docker Hub at every start).
          image: passive-impedance:0.1.0
          imagePullPolicy: IfNotPresent
          workingDir: /opt/passive-impedance
          command: ["/bin/sh", "-c"]
          args:
            - exec passive-impedance sweep sweeps/push_campaign.ron
              --shard "${JOB_COMPLETION_INDEX}/8" --jobs 2
              --out "/campaign/shards/${JOB_COMPLETION_INDEX}"
          resources:
            requests: { cpu: "2", memory: "256Mi" }
          volumeMounts:
            - { name: campaign, mountPath: /campaign }
      volumes:
        - name: campaign
          persistentVolumeClaim: { claimName: campaign }
