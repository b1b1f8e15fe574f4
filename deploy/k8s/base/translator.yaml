# Translators are replicas that each learn on their own. The model is baked into the image, read-only, at
# /srv/ling/model/model.pt (the image's LING_TRANSLATOR_CHECKPOINT; outside var/, so the
# emptyDir there does not hide it): a pod loads it in seconds and every replica starts from the
# same version; the startup probe allows 2 minutes, the image's health-check start period.
# Each replica follows the knowledge changes on the bus on its own, fetching each shared entry
# from knowledge before it learns it, and saves each version it learns in the emptyDir var/:
# a restarted container serves it again; a new pod learns the fleets' entries again from
# knowledge at its start (ListTrusted). Another model: an
# image built with another TRANSLATOR_MODEL (deploy/docker/Dockerfile).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: translator
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: translator
  template:
    metadata:
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9451"
        prometheus.io/path: /metrics
      labels:
        app.kubernetes.io/name: translator
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: translator
          image: ling/translator
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: ling-bus
            - configMapRef:
                name: ling-token
          env:
            - name: LING_KNOWLEDGE_ADDRESS
              value: knowledge:50052
            - name: LING_METRICS_ADDRESS
              value: "0.0.0.0:9451"
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9451
          volumeMounts:
            - name: var
              mountPath: /srv/ling/var
            - name: tmp
              mountPath: /tmp
            - name: tls
              mountPath: /etc/ling/tls
              readOnly: true
            - name: token
              mountPath: /etc/ling/token
              readOnly: true
          startupProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=translator, python, -m, ling.healthcheck, grpc, "127.0.0.1:50051", --timeout, "5"]
            periodSeconds: 10
            timeoutSeconds: 10
            failureThreshold: 12  # 2 minutes: loading the baked-in model takes seconds
          readinessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=translator, python, -m, ling.healthcheck, grpc, "127.0.0.1:50051", --timeout, "5"]
            periodSeconds: 10
            timeoutSeconds: 10
          livenessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=translator, python, -m, ling.healthcheck, grpc, "127.0.0.1:50051", --timeout, "5"]
            periodSeconds: 20
            timeoutSeconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 3Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: var
          emptyDir:
            sizeLimit: 1Gi
        - name: tmp
          emptyDir: {}
        # ca.crt, tls.crt, tls.key of the Certificate translator (certificates.yaml), owned by
        # the pod's fsGroup and readable by it alone.
        - name: tls
          secret:
            secretName: translator-tls
            defaultMode: 0440
        - name: token
          secret:
            secretName: ling-token-key
            defaultMode: 0440
            items:
              - key: token.pub
                path: token.pub
---
apiVersion: v1
kind: Service
metadata:
  name: translator
spec:
  selector:
    app.kubernetes.io/name: translator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
