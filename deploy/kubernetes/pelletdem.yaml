# pelletdemd on Kubernetes: one replica (the run manager and its HDF5 store are per process),
# the store on a PersistentVolumeClaim, TLS key pair and token from Secrets, gRPC health probes
# (grpc.health.v1 over TLS through grpc_health_probe; health needs no token).
#   kubectl create secret tls pelletdem-tls --cert=tls.crt --key=tls.key
#   kubectl create secret generic pelletdem-token --from-file=token=./token
#   kubectl apply -f deploy/kubernetes/pelletdem.yaml
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: pelletdem-store
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: pelletdemd
  labels: {app: pelletdemd}
spec:
  replicas: 1
  strategy: {type: Recreate}  # one writer of the store at a time
  selector:
    matchLabels: {app: pelletdemd}
  template:
    metadata:
      labels: {app: pelletdemd}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 30  # SIGTERM stores running runs INTERRUPTED
      containers:
        - name: pelletdemd
          image: pelletdem:latest
          args: ["--workers", "2", "--threads-per-run", "1", "--resume-interrupted",
                 "--tls-cert", "/etc/pelletdem/tls/tls.crt", "--tls-key", "/etc/pelletdem/tls/tls.key",
                 "--token-file", "/etc/pelletdem/token/token"]
          ports:
            - {name: grpc, containerPort: 50051}
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 8Gi}
          # the kubelet's native gRPC probe speaks plaintext only, and this port serves TLS:
          # readiness checks grpc.health.v1 over TLS with grpc_health_probe (ship it in the
          # image, e.g. COPY it in deploy/Dockerfile), liveness only that the port accepts
          readinessProbe:
            exec:
              command: ["/usr/local/bin/grpc_health_probe", "-addr=127.0.0.1:50051", "-tls",
                        "-tls-no-verify", "-service=pelletdem.v1.SimulationService"]
            periodSeconds: 10
          livenessProbe:
            tcpSocket: {port: 50051}
            initialDelaySeconds: 10
            periodSeconds: 20
          volumeMounts:
            - {name: store, mountPath: /var/lib/pelletdem}
            - {name: tls, mountPath: /etc/pelletdem/tls, readOnly: true}
            - {name: token, mountPath: /etc/pelletdem/token, readOnly: true}
      volumes:
        - name: store
          persistentVolumeClaim: {claimName: pelletdem-store}
        - name: tls
          secret: {secretName: pelletdem-tls}
        - name: token
          secret: {secretName: pelletdem-token, defaultMode: 0400}
---
apiVersion: v1
kind: Service
metadata:
  name: pelletdemd
spec:
  selector: {app: pelletdemd}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
