// OutputSet (core/io/output_set.h): a run's files appear together or not at all. The failures
// are produced for real in child processes: a process that ends at each step of the
// publication, a file size limit (RLIMIT_FSIZE) that fails a write, the async-signal-safe
// discard of a second SIGINT.
#include "core/io/output_set.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "test_paths.h"

namespace fs = std::filesystem;
using namespace superodom;

namespace {

const std::vector<std::string> kMembers = {"trajectory.tum", "keyframes.tum", "map.pcd",
                                           "report.json"};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Every entry of `dir`: a file's content, or "<dir>" for a directory.
std::map<std::string, std::string> listing(const fs::path& dir) {
  std::map<std::string, std::string> m;
  for (const auto& e : fs::directory_iterator(dir))
    m[e.path().filename().string()] = e.is_directory() ? "<dir>" : slurp(e.path());
  return m;
}

// The previous run's set: three members and a file that is no member.
std::map<std::string, std::string> writePrevious(const fs::path& dir) {
  {
    OutputSet s(dir.string(), kMembers);
    s.add("trajectory.tum", "old trajectory\n");
    s.add("map.pcd", "old map\n");
    s.add("report.json", "{\"run\": \"old\"}\n");
    s.commit("report.json");
  }
  std::ofstream(dir / "notes.txt") << "the user's own file\n";
  return listing(dir);
}

// The new run's set (no map.pcd: the old one must go with the old set).
std::map<std::string, std::string> newSet() {
  return {{"trajectory.tum", std::string(100000, 't') + "\n"},
          {"keyframes.tum", "new keyframes\n"},
          {"report.json", "{\"run\": \"new\"}\n"},
          {"notes.txt", "the user's own file\n"}};
}

void writeNew(OutputSet& s) {
  OutputSet::File& traj = s.open("trajectory.tum");
  traj.write(std::string(50000, 't'));
  traj.write(std::string(50000, 't') + "\n");
  s.add("keyframes.tum", "new keyframes\n");
  s.add("report.json", "{\"run\": \"new\"}\n");
}

// Runs `body` in a child process; returns its exit status (-signal if killed).
int inChild(const std::function<int()>& body) {
  const pid_t pid = fork();
  if (pid == 0) {
    int rc = 99;
    try {
      rc = body();
    } catch (...) {
      rc = 98;
    }
    _exit(rc);
  }
  int st = 0;
  waitpid(pid, &st, 0);
  return WIFEXITED(st) ? WEXITSTATUS(st) : -WTERMSIG(st);
}

const char* g_stop_at = nullptr;
void stopAtStep(const char* step) {
  if (g_stop_at && std::string(step) == g_stop_at) _exit(0);  // the process ends right here
}

}  // namespace

TEST(OutputSet, PublishesTheWholeSetAndNothingElse) {
  const fs::path dir = test::scratchDir("set_publish");
  OutputSet s(dir.string(), kMembers);
  writeNew(s);
  // Written, not published: nothing under a final name, only the hidden partial directory.
  const auto during = listing(dir);
  ASSERT_EQ(during.size(), 1u);
  EXPECT_EQ(during.begin()->first.rfind(".superodom-partial-", 0), 0u);
  s.commit("report.json");
  auto want = newSet();
  want.erase("notes.txt");
  EXPECT_EQ(listing(dir), want);
  EXPECT_EQ(outputSetProblem(dir.string()), "");
}

TEST(OutputSet, AnAbandonedSetLeavesThePreviousOneAsItWas) {
  const fs::path dir = test::scratchDir("set_abandon");
  const auto previous = writePrevious(dir);
  {
    OutputSet s(dir.string(), kMembers);
    writeNew(s);
  }  // an exception in the run: destroyed without commit()
  EXPECT_EQ(listing(dir), previous);
}

TEST(OutputSet, MembersOfThePreviousSetThatTheNewOneLacksGoOtherFilesStay) {
  const fs::path dir = test::scratchDir("set_stale_members");
  writePrevious(dir);
  OutputSet s(dir.string(), kMembers);
  writeNew(s);
  s.commit("report.json");
  EXPECT_EQ(listing(dir), newSet());  // old map.pcd gone, notes.txt kept
}

// The process ends at each step: before the publication (while writing, after writing) the
// previous set is untouched; during it the directory is marked incomplete for readers; in every
// case the next writer's recovery leaves exactly one whole set, with a log line, and no
// temporary entry.
TEST(OutputSet, AProcessEndingAtAnyStepLeavesOneWholeSetAfterRecovery) {
  const std::vector<std::string> steps = {"writing",
                                          "written",
                                          "marker",
                                          "unlinked",
                                          "renamed trajectory.tum",
                                          "renamed keyframes.tum",
                                          "renamed report.json",
                                          "published",
                                          "cleaned"};
  for (size_t k = 0; k < steps.size(); ++k) {
    const std::string& step = steps[k];
    SCOPED_TRACE(step);
    const fs::path dir = test::scratchDir("set_kill_" + std::to_string(k));
    const auto previous = writePrevious(dir);
    const int rc = inChild([&] {
      g_stop_at = step.c_str();
      setOutputSetCommitHookForTesting(stopAtStep);
      OutputSet s(dir.string(), kMembers);
      writeNew(s);
      if (step == "writing") _exit(0);
      s.commit("report.json");
      return 1;  // not reached for a step of commit()
    });
    ASSERT_EQ(rc, 0);
    const bool before = k <= 1, published = step == "cleaned";
    auto now = listing(dir);
    const bool marked = now.count(".superodom-committing") > 0;
    EXPECT_EQ(marked, !before && !published);
    EXPECT_EQ(!outputSetProblem(dir.string()).empty(), marked);
    if (before) {
      // The previous set, plus the dead writer's partial directory.
      size_t partial = 0;
      for (auto it = now.begin(); it != now.end();) {
        if (it->first.rfind(".superodom-partial-", 0) == 0) {
          ++partial;
          it = now.erase(it);
        } else {
          ++it;
        }
      }
      EXPECT_EQ(partial, 1u);
      EXPECT_EQ(now, previous);
    }
    std::vector<std::string> log;
    {
      OutputSet next(dir.string(), kMembers, [&](const std::string& l) { log.push_back(l); });
    }  // the next run fails: only its recovery is left
    EXPECT_EQ(log.size(), published ? 0u : 1u);
    if (!log.empty()) {
      EXPECT_NE(log[0].find(dir.string()), std::string::npos) << log[0];
    }
    EXPECT_EQ(listing(dir), before ? previous : newSet());
  }
}

TEST(OutputSet, TheRecoveryLeavesALiveWritersPartialDirectoryAlone) {
  const fs::path dir = test::scratchDir("set_live");
  OutputSet a(dir.string(), kMembers);
  a.add("report.json", "{\"run\": \"a\"}\n");
  std::vector<std::string> log;
  OutputSet b(dir.string(), kMembers, [&](const std::string& l) { log.push_back(l); });
  EXPECT_TRUE(fs::is_directory(a.partialDirectory()));
  EXPECT_NE(a.partialDirectory(), b.partialDirectory());
  EXPECT_TRUE(log.empty());
  a.commit("report.json");
  b.add("report.json", "{\"run\": \"b\"}\n");
  b.commit("report.json");
  EXPECT_EQ(listing(dir),
            (std::map<std::string, std::string>{{"report.json", "{\"run\": \"b\"}\n"}}));
}

// A file size limit makes a write fail (EFBIG, SIGXFSZ ignored as the CLI does): one error
// naming the output, and the previous set as it was.
TEST(OutputSet, AWriteFailureLeavesThePreviousSet) {
  const fs::path dir = test::scratchDir("set_fsize");
  const auto previous = writePrevious(dir);
  const int rc = inChild([&] {
    signal(SIGXFSZ, SIG_IGN);
    const struct rlimit lim = {64 * 1024, 64 * 1024};
    setrlimit(RLIMIT_FSIZE, &lim);
    try {
      OutputSet s(dir.string(), kMembers);
      OutputSet::File& f = s.open("trajectory.tum");
      for (int i = 0; i < 100; ++i) f.write(std::string(10000, 'x'));
      s.add("report.json", "{}\n");
      s.commit("report.json");
    } catch (const FileWriteError& e) {
      const std::string what = e.what();
      return what.find("trajectory.tum") != std::string::npos &&
                     what.find("File too large") != std::string::npos
                 ? 3
                 : 4;
    }
    return 5;
  });
  EXPECT_EQ(rc, 3);
  EXPECT_EQ(listing(dir), previous);
}

// The second SIGINT's handler: the unpublished files and their directory go at once.
TEST(OutputSet, DiscardingFromASignalHandlerRemovesTheUnpublishedFiles) {
  const fs::path dir = test::scratchDir("set_discard");
  const auto previous = writePrevious(dir);
  const int rc = inChild([&] {
    OutputSet s(dir.string(), kMembers);
    writeNew(s);
    OutputSet::File& more = s.open("map.pcd");
    more.write("still open\n");
    signal(SIGUSR1, [](int) { discardUnpublishedOutputSets(); });
    raise(SIGUSR1);
    _exit(0);  // as the handler's re-raise would end it
    return 1;
  });
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(listing(dir), previous);
}

TEST(OutputSet, ACorruptMarkerIsOneErrorNamingIt) {
  const fs::path dir = test::scratchDir("set_bad_marker");
  std::ofstream(dir / ".superodom-committing") << "rename ../../etc/passwd\n";
  try {
    OutputSet s(dir.string(), kMembers);
    FAIL() << "accepted";
  } catch (const FileWriteError& e) {
    EXPECT_NE(std::string(e.what()).find(".superodom-committing"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::exists(dir / ".superodom-committing"));
}

// Temporary files of older versions ("<member>.tmp.<pid>") of a process that no longer exists.
TEST(OutputSet, TemporaryFilesOfDeadProcessesGo) {
  const fs::path dir = test::scratchDir("set_legacy_tmp");
  const pid_t dead = fork();
  if (dead == 0) _exit(0);
  waitpid(dead, nullptr, 0);
  const std::string stale = "trajectory.tum.tmp." + std::to_string(dead);
  const std::string live = "trajectory.tum.tmp." + std::to_string(getpid());
  std::ofstream(dir / stale) << "partial";
  std::ofstream(dir / live) << "partial";
  std::ofstream(dir / "mine.tmp.1") << "not a member";
  std::vector<std::string> log;
  OutputSet s(dir.string(), kMembers, [&](const std::string& l) { log.push_back(l); });
  EXPECT_FALSE(fs::exists(dir / stale));
  EXPECT_TRUE(fs::exists(dir / live));
  EXPECT_TRUE(fs::exists(dir / "mine.tmp.1"));
  ASSERT_EQ(log.size(), 1u);
  EXPECT_NE(log[0].find(stale), std::string::npos) << log[0];
}

TEST(OutputSet, NamesMustBePlainAndUnique) {
  const fs::path dir = test::scratchDir("set_names");
  OutputSet s(dir.string(), kMembers);
  EXPECT_THROW(s.open("../x"), FileWriteError);
  EXPECT_THROW(s.open(".hidden"), FileWriteError);
  s.add("report.json", "{}");
  EXPECT_THROW(s.add("report.json", "{}"), FileWriteError);
  EXPECT_THROW(s.commit("keyframes.tum"), FileWriteError);  // not written
}
