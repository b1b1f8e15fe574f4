# The shared Learned Knowledge store. Its data is in Redis (LING_REDIS_URL) and pods keep nothing:
# replicas on one Redis follow its change feed and see each other's writes in the same order;
# the writer publishes each change on the bus.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: knowledge
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: knowledge
  template:
    metadata:
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9452"
        prometheus.io/path: /metrics
      labels:
        app.kubernetes.io/name: knowledge
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: knowledge
          image: ling/knowledge
          imagePullPolicy: IfNotPresent
          envFrom:
            - configMapRef:
                name: ling-bus
            - configMapRef:
                name: ling-token
          env:
            - name: LING_REDIS_URL
              value: redis://redis:6379/0
            - name: LING_METRICS_ADDRESS
              value: "0.0.0.0:9452"
          ports:
            - name: grpc
              containerPort: 50052
            - name: metrics
              containerPort: 9452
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
          readinessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=knowledge, python, -m, ling.healthcheck, grpc, "127.0.0.1:50052", --timeout, "5"]
            periodSeconds: 10
            timeoutSeconds: 10
          livenessProbe:
            exec:
              command: [env, LING_PROBE_IDENTITY=knowledge, python, -m, ling.healthcheck, grpc, "127.0.0.1:50052", --timeout, "5"]
            initialDelaySeconds: 10
            periodSeconds: 20
            timeoutSeconds: 10
          resources:
            requests:
              cpu: 100m
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
      volumes:
        - name: var
          emptyDir: {}
        - name: tmp
          emptyDir: {}
        # ca.crt, tls.crt, tls.key of the Certificate knowledge (certificates.yaml), owned by
        # the pod's fsGroup and readable by it alone.
        - name: tls
          secret:
            secretName: knowledge-tls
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
  name: knowledge
spec:
  selector:
    app.kubernetes.io/name: knowledge
  ports:
    - name: grpc
      port: 50052
      targetPort: grpc
