# Translators are stateless replicas: each loads var/translator/model.pt, or trains it on its
# first start (minutes, hence the startup probe), and each follows the knowledge changes on the
# bus on its own, fetching each shared entry from knowledge before it learns it. The checkpoint lives in an emptyDir: a new pod trains again unless the image
# or an overlay provides one (deploy/README.md).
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
          env:
            - name: LING_KNOWLEDGE_ADDRESS
              value: knowledge:50052
          ports:
            - name: grpc
              containerPort: 50051
          volumeMounts:
            - name: var
              mountPath: /srv/ling/var
            - name: tmp
              mountPath: /tmp
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            failureThreshold: 120
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 20
            timeoutSeconds: 5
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
