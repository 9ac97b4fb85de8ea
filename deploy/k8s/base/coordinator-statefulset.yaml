# The coordinator: exactly one per database. A StatefulSet of one with a ReadWriteOnce
# claim: an update deletes the old pod before starting the new one, so two coordinators
# never open the same SQLite file. Never scale it beyond 1. On restart every queued or
# running job resumes from its stored evaluations (none is simulated twice).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: pco-coordinator
  labels:
    app.kubernetes.io/name: pco
    app.kubernetes.io/component: coordinator
spec:
  replicas: 1
  serviceName: pco-coordinator-headless
  selector:
    matchLabels:
      app.kubernetes.io/name: pco
      app.kubernetes.io/component: coordinator
  updateStrategy:
    type: RollingUpdate
  template:
    metadata:
      labels:
        app.kubernetes.io/name: pco
        app.kubernetes.io/component: coordinator
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      # SIGTERM: stops the searches (they resume at the next start), then exits.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: coordinator
          image: pco-optimizer
          imagePullPolicy: IfNotPresent
          command: ["coordinator"]
          args:
            - serve
            - --listen
            - 0.0.0.0:8080
            - --db
            - /data/coordinator.db
            # Registered workers' addresses must lie in --register-allow (default loopback
            # and the private ranges, 10/8 among them). Pod IPs elsewhere, e.g. in
            # 100.64.0.0/10: add `- --register-allow` `- 100.64.0.0/10` (the list replaces
            # the default).
          env:
            # Bearer token of the API (users only). Required: without it a non-loopback
            # --listen refuses to start.
            - name: PCO_TOKEN
              valueFrom:
                secretKeyRef:
                  name: pco-tokens
                  key: PCO_TOKEN
            # The workers' registration credential (POST /v1/workers and nothing else);
            # must differ from PCO_TOKEN. Without it registration is closed (401).
            - name: PCO_REGISTER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: pco-tokens
                  key: PCO_REGISTER_TOKEN
            # The key of the workers' bearers: to the worker at URL u the coordinator presents
            # hex(HMAC-SHA256(PCO_WORKER_TOKEN, u)), never the token itself.
            - name: PCO_WORKER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: pco-tokens
                  key: PCO_WORKER_TOKEN
            - name: RUST_LOG
              value: info
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          # Opening the database, migrating it and resuming jobs happen before it serves.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir: {}
  # The database: one ReadWriteOnce claim, kept when the StatefulSet is deleted or scaled.
  volumeClaimTemplates:
    - metadata:
        name: data
        labels:
          app.kubernetes.io/name: pco
          app.kubernetes.io/component: coordinator
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 1Gi
